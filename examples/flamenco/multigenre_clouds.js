// Multigenre Clouds: a Flamenco 3 job type that bakes a sky's VDB sequence once, then renders its frames in
// chunks with Blender (the Multigenre Clouds engine or Cycles, as the file is set up).
//
// Install: copy this file into the `scripts/` folder beside the Flamenco Manager executable and restart the
// Manager; "Multigenre Clouds: Bake and Render" then appears among the job types of Blender's Flamenco add-on.
// The workers' Blender needs the Multigenre Clouds extension installed and enabled.

const JOB_TYPE = {
    label: "Multigenre Clouds: Bake and Render",
    description: "Bake the scene's sky to a VDB sequence once, then render the frames in chunks",
    settings: [
        { key: "frames", type: "string", required: true,
          eval: "f'{C.scene.frame_start}-{C.scene.frame_end}'",
          evalInfo: { showLinkButton: true, description: "Scene frame range" },
          description: "Frames to bake and render, as A-B" },
        { key: "chunk_size", type: "int32", default: 4, propargs: { min: 1 }, visible: "submission",
          description: "Frames per render task (Blender starts once per task)" },
        { key: "render_output_root", type: "string", subtype: "dir_path", required: true, visible: "submission",
          description: "Folder of the rendered frames" },
        { key: "render_output_path", type: "string", subtype: "file_path", editable: false,
          eval: "str(Path(abspath(settings.render_output_root), jobname, '######'))",
          description: "Where the frames are written" },
        { key: "blendfile", type: "string", required: true, visible: "web",
          description: "The .blend file to bake and render" },
        { key: "format", type: "string", required: true, eval: "C.scene.render.image_settings.file_format",
          visible: "web" },
    ],
};

// The frame range "A-B" (or "A") as [first, last]; other forms are refused, because the bake covers one range.
function frameRange(frames) {
    const m = /^\s*(-?\d+)\s*(?:(?:-|\.\.)\s*(-?\d+)\s*)?$/.exec(`${frames}`);
    if (!m) {
        throw `frames must be one range A-B for a sky bake, got "${frames}"`;
    }
    const first = parseInt(m[1], 10);
    const last = m[2] === undefined ? first : parseInt(m[2], 10);
    if (last < first) {
        throw `frames "${frames}": the last frame is before the first`;
    }
    return [first, last];
}

// The Python the bake task runs inside Blender: bake the range to the sky's VDB sequence, then save the file so
// that the render tasks open it with the Volume object playing that sequence.  A failed bake raises, and
// --python-exit-code makes Blender exit non-zero, so Flamenco marks the task failed.
function bakeScript(first, last) {
    return [
        "import bpy",
        "scene = bpy.context.scene",
        `scene.frame_start, scene.frame_end = ${first}, ${last}`,
        "result = bpy.ops.multigenre.bake(frames='RANGE')",
        "assert result == {'FINISHED'}, f'the sky bake did not finish: {result}'",
        "bpy.ops.wm.save_mainfile()",
    ].join("; ");
}

function compileJob(job) {
    const settings = job.settings;
    const [first, last] = frameRange(settings.frames);
    const renderOutput = settings.render_output_path;
    if (!renderOutput) {
        throw "no render_output_path setting";
    }

    const bakeTask = author.Task("bake-sky", "blender");
    bakeTask.addCommand(author.Command("blender-render", {
        exe: "{blender}",
        exeArgs: "{blenderArgs}",
        argsBefore: [],
        blendfile: settings.blendfile,
        args: ["--python-exit-code", "1", "--python-expr", bakeScript(first, last)],
    }));
    job.addTask(bakeTask);

    for (let start = first; start <= last; start += settings.chunk_size) {
        const end = Math.min(start + settings.chunk_size - 1, last);
        const task = author.Task(`render-${start}-${end}`, "blender");
        task.addCommand(author.Command("blender-render", {
            exe: "{blender}",
            exeArgs: "{blenderArgs}",
            argsBefore: [],
            blendfile: settings.blendfile,
            args: [
                "--render-output", renderOutput,
                "--render-format", settings.format,
                "--render-frame", `${start}..${end}`,
            ],
        }));
        task.addDependency(bakeTask);
        job.addTask(task);
    }
}
