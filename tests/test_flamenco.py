"""The Flamenco job type: compiled by Node.js against a stand-in for Flamenco's job-compiler API, and its bake
task's Python run in Blender."""
import json
import shutil
import subprocess

import pytest
from conftest import REPO

JOB_TYPE = REPO / "examples" / "flamenco" / "multigenre_clouds.js"

# What Flamenco's Manager gives a job-type script (author.Task / author.Command / job.addTask /
# task.addDependency / print), recording the tasks instead of scheduling them.
HARNESS = """
const fs = require("fs"), vm = require("vm");
const [file, settings] = [process.argv[1], JSON.parse(process.argv[2])];  // node -e: no script in argv
const tasks = [];
const author = {
  Task(name, type) {
    const t = { name, type, commands: [], depends: [] };
    t.addCommand = (c) => t.commands.push(c);
    t.addDependency = (d) => t.depends.push(d.name);
    return t;
  },
  Command(type, parameters) { return { type, parameters }; },
};
const job = { settings, addTask: (t) => tasks.push(t) };
const context = { author, print: () => {}, path: require("path") };
vm.runInNewContext(fs.readFileSync(file, "utf8") + "\\ncompileJob(job);", { ...context, job });
console.log(JSON.stringify(tasks.map(({ name, type, commands, depends }) => ({ name, type, commands, depends }))));
"""


def _compile(settings):
    node = shutil.which("node")
    if node is None:
        pytest.skip("Node.js is not installed")
    return subprocess.run([node, "-e", HARNESS, str(JOB_TYPE), json.dumps(settings)], capture_output=True,
                          text=True, timeout=60)


SETTINGS = {"frames": "1-10", "chunk_size": 4, "render_output_path": "/farm/out/front/######",
            "blendfile": "/farm/front.blend", "format": "OPEN_EXR"}


def test_the_job_bakes_once_then_renders_chunks_after_it():
    proc = _compile(SETTINGS)
    assert proc.returncode == 0, proc.stderr
    tasks = json.loads(proc.stdout)
    assert [t["name"] for t in tasks] == ["bake-sky", "render-1-4", "render-5-8", "render-9-10"]
    bake = tasks[0]["commands"][0]["parameters"]
    assert bake["blendfile"] == "/farm/front.blend" and bake["args"][:2] == ["--python-exit-code", "1"]
    assert "scene.frame_start, scene.frame_end = 1, 10" in bake["args"][3]
    for task in tasks[1:]:
        assert task["depends"] == ["bake-sky"]
        args = task["commands"][0]["parameters"]["args"]
        assert args[args.index("--render-output") + 1] == "/farm/out/front/######"
    last = tasks[-1]["commands"][0]["parameters"]["args"]
    assert last[last.index("--render-frame") + 1] == "9..10"


@pytest.mark.parametrize("frames", ["1-3,7", "5-2", "all"])
def test_frames_that_are_not_one_range_are_refused(frames):
    proc = _compile({**SETTINGS, "frames": frames})
    assert proc.returncode != 0 and "frames" in proc.stderr


def test_the_bake_task_bakes_the_sequence_and_saves_the_file(blender, empty_scene, tmp_path):
    proc = _compile({**SETTINGS, "frames": "2-3"})
    script = json.loads(proc.stdout)[0]["commands"][0]["parameters"]["args"][3]
    s = empty_scene.multigenre_sky
    s.x_range, s.y_range, s.z_range, s.voxel_size = (-800, 800), (-800, 800), (0, 2000), 50.0
    s.genres.clear()
    blender.ops.multigenre.add_genre(genre="stratus")
    s.output_path = "//vdb/sky.vdb"
    blender.ops.wm.save_as_mainfile(filepath=str(tmp_path / "front.blend"))
    exec(script, {"__name__": "flamenco_bake"})
    assert sorted(p.name for p in (tmp_path / "vdb").iterdir()) == ["sky_0002.vdb", "sky_0003.vdb"]
    blender.ops.wm.open_mainfile(filepath=str(tmp_path / "front.blend"))
    scene = blender.context.scene
    volume = scene.multigenre_sky.volume_object.data
    assert (scene.frame_start, scene.frame_end) == (2, 3)
    assert volume.is_sequence and volume.frame_start == 2 and volume.frame_duration == 2
