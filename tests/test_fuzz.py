"""A bounded fuzz run in the test command: generated sky files, coverage maps and VDB inputs, each run by the
command line, end in a result or one clean error line (tests/fuzz.py says what each means)."""
import tempfile
from pathlib import Path

import fuzz
import pytest
from hypothesis import HealthCheck, given, settings

CASES = 12      # about half a minute here; benchmarks/stress.py runs thousands


@settings(max_examples=CASES, deadline=None, derandomize=True, database=None,
          suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large])
@given(fuzz.cases())
def test_fuzzed_inputs_end_in_a_result_or_one_clean_error(case):
    with tempfile.TemporaryDirectory(prefix="multigenre-fuzz-") as folder:
        outcome = fuzz.run(case, Path(folder))
    assert not outcome.failed, f"{outcome.kind}: {outcome.detail}\nargs: {case.args}\nsky.toml:\n" \
                               f"{case.files['sky.toml'].decode(errors='replace')}"


@pytest.mark.parametrize("text, kind", [
    (b'[domain]\nx = [-400.0, 400.0]\ny = [-400.0, 400.0]\nz = [0.0, 1500.0]\nvoxel_size = 50.0\n'
     b'[genres.stratus]\ncoverage = 1.0\n', "result"),
    (b"seed = \n", "clean error"),
])
def test_the_harness_tells_a_result_from_a_clean_error(text, kind, tmp_path):
    case = fuzz.Case({"sky.toml": text}, ["render", "sky.toml", "-o", "out/sky.exr", "--width", "8", "--height",
                                          "6", "--quality", "draft", "-q"])
    assert fuzz.run(case, tmp_path).kind == kind


def test_the_harness_calls_a_traceback_a_signal_or_a_leftover_a_failure(tmp_path):
    traceback = 'Traceback (most recent call last):\n  File "x.py"\nIndexError: index 3\nerror: x\n'
    assert fuzz.judge(1, traceback, tmp_path).kind == "crash"
    assert fuzz.judge(-11, "", tmp_path).kind == "crash"
    assert fuzz.judge(1, "error: one\nerror: two\n", tmp_path).kind == "crash"
    assert fuzz.judge(0, "", tmp_path).kind == "bad output"                 # success and nothing written
    assert fuzz.judge(1, 'nanobind: leaked 1 instances!\n - leaked type "Axis"\nerror: x\n',
                      tmp_path).kind == "clean error"                      # OpenVDB's binding chatter at exit
    (tmp_path / "out").mkdir()
    (tmp_path / "out" / ".sky.exr.host-1-abcd.tmp.exr").write_bytes(b"")
    assert fuzz.judge(1, "error: x\n", tmp_path).kind == "lost files"
