"""Frame ranges on a Dask cluster: the same images as a serial run, nothing lost when a worker dies, nothing done
twice on a re-run, and a frame that keeps failing named in a non-zero exit."""
import os
import signal
import subprocess
import sys
import threading
import time

import numpy as np
import pytest
from conftest import REPO
from distributed import WorkerPlugin

from addon import cli, frames
from addon.core import bundled

SKY = ('seed = 2\n[animation]\nframe_start = 1\nframe_end = 6\nhours_per_frame = 0.05\n'
       '[domain]\nx = [-800.0, 800.0]\ny = [-800.0, 800.0]\nz = [0.0, 2400.0]\nvoxel_size = 50.0\n'
       '[wind]\nvelocity = [3.0, 0.0]\n'
       '[genres.stratus]\ncoverage = 0.8\nwind = [0.0, 0.0]\n'
       '[genres.cumulus]\ncoverage = { source = "keys", keys = [{ frame = 1, image = "a.npy" }] }\n'
       '[camera]\nposition = [0.0, -2500.0, 300.0]\ntarget = [0.0, 0.0, 1200.0]\n')
SIZE = ["--width", "40", "--height", "30", "--quality", "draft"]


@pytest.fixture
def front(tmp_path):
    img = np.zeros((16, 16))
    img[:, :6] = 1.0
    np.save(tmp_path / "a.npy", img)
    (tmp_path / "front.toml").write_text(SKY)
    return tmp_path / "front.toml"


def _render(sky, pattern, *extra, env=None):
    return subprocess.run([sys.executable, "-m", "addon", "render", sky, "-o", pattern, "-q", *SIZE, *extra],
                          cwd=REPO, capture_output=True, text=True, timeout=600, env=env)


def _pixels(path):
    inp = bundled.openimageio().ImageInput.open(str(path))
    try:
        return inp.read_image("float"), inp.spec().getattribute(frames.STAMP_ATTRIBUTE)
    finally:
        inp.close()


def _job(sky, pattern, first, last):
    return frames.FrameJob(sky.resolve(), str(pattern), tuple(range(first, last + 1)), 40, 30, quality="draft")


def test_a_render_does_not_depend_on_the_thread_count(small_sky):
    import numba

    from addon.core.render import from_sky, renderer
    if numba.config.NUMBA_NUM_THREADS < 2:
        pytest.skip("needs two threads")
    settings = from_sky.settings(small_sky, quality="draft")
    images = []
    for threads in (1, 2):
        numba.set_num_threads(threads)
        try:
            images.append(renderer.render(from_sky.scene(small_sky), settings, 32, 24).rgb)
        finally:
            numba.set_num_threads(numba.config.NUMBA_NUM_THREADS)
    assert images[0].max() > 0
    assert np.array_equal(images[0], images[1])     # the light solve's photon tallies are summed in fixed lanes


def test_a_local_cluster_renders_what_a_serial_run_renders(front, tmp_path):
    serial = _render(front, tmp_path / "serial" / "f_####.exr", "--frames", "1-5")
    assert serial.returncode == 0, serial.stderr
    temporary = tmp_path / "tmp"
    temporary.mkdir()
    farm = _render(front, tmp_path / "farm" / "f_####.exr", "--frames", "1-5", "--cluster", "local:2",
                   env={**os.environ, "TMPDIR": str(temporary)})
    assert farm.returncode == 0, farm.stderr
    assert "5 frames rendered, 0 up to date" in farm.stderr and "on 2 workers" in farm.stderr
    for f in range(1, 6):
        a, stamp_a = _pixels(tmp_path / "serial" / f"f_{f:04d}.exr")
        b, stamp_b = _pixels(tmp_path / "farm" / f"f_{f:04d}.exr")
        assert np.array_equal(a, b), f"frame {f} differs"
        assert stamp_a == stamp_b and len(stamp_a) == 32
    assert not any(p.name.startswith("dask") for p in tmp_path.iterdir())
    assert not any(temporary.iterdir())     # the cluster's folders, the workers' Blender session folders too


def test_a_rerun_renders_only_the_frames_that_are_missing_or_not_whole(front, tmp_path):
    pattern = tmp_path / "img" / "f_####.exr"
    assert _render(front, pattern, "--frames", "1-4").returncode == 0
    paths = {f: tmp_path / "img" / f"f_{f:04d}.exr" for f in range(1, 5)}
    kept = {f: paths[f].stat().st_mtime_ns for f in (1, 4)}
    paths[2].unlink()                                   # an interrupted run never wrote it
    paths[3].write_bytes(paths[3].read_bytes()[:300])   # copied half-way by a sync tool
    again = _render(front, pattern, "--frames", "1-4", "--cluster", "local:1")
    assert again.returncode == 0, again.stderr
    assert "2 frames rendered, 2 up to date" in again.stderr
    assert {f: paths[f].stat().st_mtime_ns for f in (1, 4)} == kept
    stamp = _job(front, pattern, 1, 4).stamp()
    assert all(frames.is_up_to_date(paths[f], stamp, f) for f in range(1, 5))
    # A changed sky file makes every frame stale; so does a changed input file (the coverage map).
    front.write_text(SKY.replace("seed = 2", "seed = 3"))
    assert frames.frames_to_render(_job(front, pattern, 1, 4), _job(front, pattern, 1, 4).stamp()) == [1, 2, 3, 4]
    serial = _render(front, pattern, "--frames", "1-4")
    assert serial.returncode == 0 and serial.stderr.count("wrote") == 4
    assert all(paths[f].stat().st_mtime_ns != kept[f] for f in (1, 4))
    stamp = _job(front, pattern, 1, 4).stamp()
    np.save(tmp_path / "a.npy", np.ones((16, 16)))
    assert _job(front, pattern, 1, 4).stamp() != stamp
    assert frames.frames_to_render(_job(front, pattern, 1, 4), _job(front, pattern, 1, 4).stamp()) == [1, 2, 3, 4]


def test_overwrite_renders_up_to_date_frames_again(front, tmp_path):
    pattern = tmp_path / "f_##.png"
    assert _render(front, pattern, "--frames", "2-3").returncode == 0
    before = (tmp_path / "f_02.png").stat().st_mtime_ns
    kept = _render(front, pattern, "--frames", "2-3")
    assert kept.returncode == 0 and (tmp_path / "f_02.png").stat().st_mtime_ns == before
    again = _render(front, pattern, "--frames", "2-3", "--overwrite")
    assert again.returncode == 0 and (tmp_path / "f_02.png").stat().st_mtime_ns != before
    stamp = _job(front, pattern, 2, 3).stamp()
    assert frames.is_up_to_date(tmp_path / "f_03.png", stamp, 3)       # PNG keeps the stamp too
    assert not frames.is_up_to_date(tmp_path / "f_03.png", stamp, 2)   # ... and the frame it shows


@pytest.fixture
def cluster():
    from distributed import Client

    from addon import farm
    with farm.local_cluster(2) as c, Client(c) as client:
        yield c, client


def test_a_killed_worker_still_yields_every_frame(front, tmp_path, cluster):
    c, client = cluster
    pids = client.run(os.getpid)
    killed = []

    def kill_one_while_it_renders():
        deadline = time.time() + 300
        while time.time() < deadline and not killed:
            busy = [w for w, tasks in client.processing().items() if tasks]
            if busy:
                time.sleep(1.5)                 # inside its first frame (the first frame loads the kernels)
                os.kill(pids[busy[0]], signal.SIGKILL)
                killed.append(busy[0])
            time.sleep(0.05)
    killer = threading.Thread(target=kill_one_while_it_renders)
    killer.start()
    pattern = tmp_path / "f_####.exr"
    code = cli.main(["render", str(front), "-o", str(pattern), "-q", *SIZE, "--frames", "1-6",
                     "--scheduler", c.scheduler_address, "--chunk", "3"])
    killer.join()
    assert killed, "no worker was seen rendering"
    assert code == 0
    stamp = _job(front, pattern, 1, 6).stamp()
    for f in range(1, 7):
        assert frames.is_up_to_date(tmp_path / f"f_{f:04d}.exr", stamp, f)
    assert not list(tmp_path.glob(".*.tmp*"))          # the killed frame's temporary went with the next write


class _FailFrameThree(WorkerPlugin):
    """A worker plugin: writing frame 3 fails on every worker (a disk that refuses that one file)."""

    def setup(self, worker):
        from addon.core import atomic
        from addon.core.render import image
        write = image.write

        def failing_write(output, path, *args, **kwargs):
            if str(path).endswith("0003.exr"):
                raise atomic.OutputError(f"cannot write {path}: No space left on device")
            return write(output, path, *args, **kwargs)
        image.write = failing_write


def test_a_frame_that_fails_twice_is_named_and_the_others_complete(front, tmp_path, cluster, capsys):
    import cloudpickle
    c, client = cluster
    cloudpickle.register_pickle_by_value(sys.modules[__name__])
    try:
        client.register_plugin(_FailFrameThree(), name="fail-frame-three")
    finally:
        cloudpickle.unregister_pickle_by_value(sys.modules[__name__])
    pattern = tmp_path / "f_####.exr"
    code = cli.main(["render", str(front), "-o", str(pattern), "-q", *SIZE, "--frames", "1-5",
                     "--scheduler", c.scheduler_address])
    err = capsys.readouterr().err
    assert code == 1
    assert "error: frame 3: cannot write" in err and "No space left on device" in err
    assert "1 of 5 frames failed twice: 3" in err and "tried again: 3" in err
    assert sorted(p.name for p in tmp_path.glob("f_*.exr")) == [f"f_{f:04d}.exr" for f in (1, 2, 4, 5)]


def test_a_serial_range_goes_on_past_a_failing_frame(front, tmp_path, monkeypatch, capsys):
    from addon.core.render import image
    monkeypatch.setattr(image, "write", image.write)    # the original comes back after the test
    _FailFrameThree().setup(None)
    code = cli.main(["render", str(front), "-o", str(tmp_path / "f_####.exr"), "-q", *SIZE, "--frames", "2-4"])
    err = capsys.readouterr().err
    assert code == 1 and "error: frame 3: cannot write" in err and "1 of 3 frames failed: 3" in err
    assert sorted(p.name for p in tmp_path.glob("f_*.exr")) == ["f_0002.exr", "f_0004.exr"]


def test_frame_lists_are_cut_into_runs():
    assert frames.chunks([1, 2, 3, 4, 5, 8, 9], 2) == [[1, 2], [3, 4], [5], [8, 9]]
    assert frames.frame_ranges([9, 1, 2, 3, 7]) == "1-3, 7, 9"
    from addon import farm
    assert farm.default_chunk_size(25, 2) == 13 and farm.default_chunk_size(3, 8) == 1


def test_cluster_options_are_checked(front, tmp_path):
    bad = _render(front, tmp_path / "f_####.exr", "--frames", "1-2", "--cluster", "remote")
    assert bad.returncode == 2 and "--scheduler tcp://HOST:8786" in bad.stderr
    both = _render(front, tmp_path / "f_####.exr", "--cluster", "local", "--scheduler", "tcp://x:1")
    assert both.returncode == 2 and "not allowed with" in both.stderr


def test_the_shell_recipe_renders_runs_of_frames_from_any_folder(front, tmp_path):
    script = REPO / "examples" / "farm" / "render_frames.sh"
    for first, last in ((1, 2), (3, 3), (1, 3)):
        proc = subprocess.run(["sh", str(script), "front.toml", str(first), str(last), "out/f_####.exr", *SIZE],
                              cwd=tmp_path, capture_output=True, text=True, timeout=600)
        assert proc.returncode == 0, proc.stderr
    assert proc.stderr.count("up to date") == 3                 # the last run found every frame done
    stamp = _job(front, tmp_path / "out" / "f_####.exr", 1, 3).stamp()
    assert all(frames.is_up_to_date(tmp_path / "out" / f"f_{f:04d}.exr", stamp, f) for f in (1, 2, 3))
    usage = subprocess.run(["sh", str(script), "front.toml"], capture_output=True, text=True)
    assert usage.returncode == 2 and "usage:" in usage.stderr


def test_parts_shared_through_a_folder_are_reused_by_another_process(front, tmp_path):
    from addon.core import bake
    from addon.core import sky as sky_mod
    sky = sky_mod.load(front)
    first = bake.bake(sky.at_frame(1), cache=bake.PartFolder(tmp_path / "parts"))
    assert first.stats["parts_reused"] == [] and len(list((tmp_path / "parts").glob("*.npz"))) == 2
    other = bake.PartFolder(tmp_path / "parts")                # another worker: nothing in its memory
    second = bake.bake(sky.at_frame(2), cache=other)
    assert second.stats["parts_reused"] == ["stratus"]          # the calm deck; the cumulus moved
    alone = bake.bake(sky.at_frame(2))
    assert np.array_equal(second.sigma, alone.sigma) and np.array_equal(second.mu, alone.mu)
    for f in (tmp_path / "parts").glob("*.npz"):
        f.write_bytes(f.read_bytes()[:100])                     # not whole: baked again, not trusted
    third = bake.bake(sky.at_frame(2), cache=bake.PartFolder(tmp_path / "parts"))
    assert third.stats["parts_reused"] == [] and np.array_equal(third.sigma, alone.sigma)


def test_shared_parts_on_a_cluster_give_the_same_images(front, tmp_path):
    assert _render(front, tmp_path / "serial" / "f_####.exr", "--frames", "1-4").returncode == 0
    shared = _render(front, tmp_path / "farm" / "f_####.exr", "--frames", "1-4", "--cluster", "local:2",
                     "--chunk", "1", "--share-parts")
    assert shared.returncode == 0, shared.stderr
    assert "4 frames rendered" in shared.stderr and "0 genre bakes reused" not in shared.stderr
    for f in range(1, 5):
        assert np.array_equal(_pixels(tmp_path / "serial" / f"f_{f:04d}.exr")[0],
                              _pixels(tmp_path / "farm" / f"f_{f:04d}.exr")[0])
    assert not (tmp_path / "farm" / ".multigenre-parts").exists()     # removed at the end
    alone = _render(front, tmp_path / "x_####.exr", "--frames", "1-2", "--share-parts")
    assert alone.returncode == 2 and "need --cluster or --scheduler" in alone.stderr
