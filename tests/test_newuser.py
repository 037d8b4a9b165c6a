"""What a new user hits (issue 16): one sentence and exit 2 for every failure a user can
cause, help for every argument, the river as a user reads it in summary.json, GIFs with a
frame time, progress that counts from after the compile, and the small items."""

import argparse
import io
import json
import os
import stat
import subprocess
import sys

import numpy as np
import pytest

from ca_river import cli
from ca_river.model.engine import backend_works
from ca_river.model.scene import load_scene
from tests.conftest import run_cli

TINY = ["--set", "run.duration_s=1", "--set", "lattice.size_cm=2", "--set", "run.snapshot_every_s=0.5"]


def _one_sentence(res):
    assert res.returncode == 2, res.stderr
    assert "Traceback" not in res.stderr
    errors = [ln for ln in res.stderr.splitlines() if ln.startswith("ca-river: error:")]
    assert len(errors) == 1, res.stderr
    return errors[0]


@pytest.mark.skipif(backend_works("cuda"), reason="this machine has a CUDA device")
def test_a_missing_backend_is_one_sentence_naming_the_available_ones(tmp_path):
    line = _one_sentence(run_cli("run", "--arch", "cuda", "--out", str(tmp_path / "o"), *TINY, "--quiet"))
    assert "no working CUDA device" in line and "available here: cpu" in line and "NVIDIA" in line


def test_too_many_threads_are_clamped_with_a_notice(tmp_path):
    out = tmp_path / "o"
    res = run_cli("run", "--threads", "100000", "--out", str(out), *TINY, "--quiet", timeout=120)
    assert res.returncode == 0, res.stderr
    assert f"using {os.cpu_count()}" in res.stderr
    assert json.loads((out / "summary.json").read_text())["threads"] == os.cpu_count()


@pytest.mark.parametrize("verb", ["keys", "presets", "scenes"])
def test_a_closed_pipe_ends_quietly(verb):
    env = dict(os.environ, TI_SKIP_VERSION_CHECK="ON")
    proc = subprocess.Popen([sys.executable, "-m", "ca_river.cli", verb], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, env=env)
    proc.stdout.close()                   # the reader is gone before the first line (`| head -0`)
    err = proc.stderr.read().decode()
    assert proc.wait(timeout=60) == 0 and "Traceback" not in err and "BrokenPipe" not in err


def test_resume_refuses_a_scene_and_names_a_missing_folder(tmp_path):
    line = _one_sentence(run_cli("run", "river", "--resume", str(tmp_path)))
    assert "takes no scene" in line and "'river'" in line
    line = _one_sentence(run_cli("run", "--resume", str(tmp_path / "nowhere")))
    assert "no such folder" in line


def test_no_verb_prints_the_help_and_V_the_version(capsys):
    assert cli.main([]) == 0
    assert "usage: ca-river" in capsys.readouterr().out
    with pytest.raises(SystemExit) as stop:
        cli.main(["-V"])
    assert stop.value.code == 0 and capsys.readouterr().out.startswith("ca-river ")


def _subparsers():
    ap = cli._parser()
    sub = next(a for a in ap._actions if isinstance(a, argparse._SubParsersAction))
    return ap, sub.choices


def test_every_argument_has_help_and_every_verb_an_example():
    _, verbs = _subparsers()
    for name, parser in verbs.items():
        for action in parser._actions:
            if not isinstance(action, argparse._HelpAction):
                assert action.help, f"{name} {action.dest} has no help"
        assert "example" in (parser.epilog or ""), f"{name} has no example"
    run_help = verbs["run"].format_help()
    for scene in ("bcii", "bci", "river", "cone", "hele_shaw"):
        assert f"  {scene} " in run_help


def test_each_experiment_has_its_own_options_description_and_running_time():
    _, verbs = _subparsers()
    exp = verbs["experiment"]
    names = next(a for a in exp._actions if isinstance(a, argparse._SubParsersAction)).choices
    assert set(names) == set(cli.EXPERIMENTS)
    for name, parser in names.items():
        text = parser.format_help()
        assert "Running time" in text and "example" in text, name
        for action in parser._actions:
            if not isinstance(action, argparse._HelpAction):
                assert action.help, f"experiment {name} {action.dest} has no help"
    # an option of another experiment is refused, not silently ignored
    assert "--gaps" in names["hele-shaw"].format_help() and "--gaps" not in names["kinematics"].format_help()
    with pytest.raises(SystemExit):
        cli._parser().parse_args(["experiment", "stability", "--fluxes", "1"])


def test_readme_synopsis_names_every_verb():
    readme = open(os.path.join(os.path.dirname(__file__), "..", "README.md")).read()
    _, verbs = _subparsers()
    for name in verbs:
        assert f"ca-river {name}" in readme


def test_run_outputs_for_a_user(tmp_path):
    """summary.json's river block, the t = 0 regime, CSV cells, file modes, the GIF's frame time."""
    import imageio.v3 as iio
    from PIL import Image

    from ca_river.running.render import frame_ms

    out = tmp_path / "o"
    res = run_cli("run", "--out", str(out), *TINY, "--gif", "--quiet", timeout=200)
    assert res.returncode == 0, res.stderr
    summary = json.loads((out / "summary.json").read_text())
    river = summary["river"]
    for key in ("onset_time_s", "onset_radius_cm", "turns_after_onset", "direction", "net_turns"):
        assert key in river
    assert "revolutions" not in river
    assert summary["threads"] >= 1
    lines = (out / "timeseries.csv").read_text().splitlines()
    header = lines[0].split(",")
    first = dict(zip(header, lines[1].split(",")))
    assert first["time_s"] == "0.0" and first["regime"] == "none"
    assert all(len(cell) < 18 for line in lines[1:] for cell in line.split(","))   # no 0.7000000000000001
    mask = 0o666 & ~_umask()
    for name in ("summary.json", "timeseries.csv", "scene.toml", "pile.gif"):
        assert stat.S_IMODE((out / name).stat().st_mode) == mask, name
    gif = Image.open(out / "pile.gif")
    delays = []
    for k in range(gif.n_frames):
        gif.seek(k)
        delays.append(gif.info["duration"])
    assert delays and all(d == frame_ms(8.0) for d in delays)
    frames = iio.imread(out / "pile.gif", index=None)
    assert len(frames) == len(list((out / "snapshots").glob("*.npz"))) == 3
    assert not np.array_equal(frames[-1], frames[-2])


def _umask():
    mask = os.umask(0o022)
    os.umask(mask)
    return mask


def test_a_scene_file_with_a_byte_order_mark_is_read(tmp_path):
    path = tmp_path / "bom.toml"
    path.write_bytes("\ufeff[source]\nflux_cm3_s = 0.25\n".encode("utf-8"))
    scene, _ = load_scene(str(path))
    assert scene["source"]["flux_cm3_s"] == 0.25


def test_progress_counts_from_after_the_compile_and_writes_lines_off_a_terminal(monkeypatch):
    from ca_river.running import runner

    clock = iter([1000.0, 1002.0, 1010.0, 1011.0])
    monkeypatch.setattr(runner.time, "perf_counter", lambda: next(clock))
    stream = io.StringIO()
    bar = runner.Progress(100.0, stream=stream, every_s=5.0)
    bar.update(1.0)      # after the compile: the rates count from here
    bar.update(3.0)      # 2 s later: no line (every 5 s off a terminal)
    bar.update(11.0)     # 10 s after the first: 1 simulated second per second, 89 s left
    bar.update(100.0)    # the end always gets a line
    lines = stream.getvalue().splitlines()
    assert len(lines) == 3
    assert "t = 11.0 / 100.0 s" in lines[1] and "left ~01:29" in lines[1]
    bar.stage("rendering")
    assert stream.getvalue().endswith("ca-river: rendering\n")


def test_progress_on_a_terminal_ends_its_line_before_a_message():
    from ca_river.running import runner

    class Terminal(io.StringIO):
        def isatty(self):
            return True

        def fileno(self):        # no size known (a fresh pseudo-terminal reports 0 x 0)
            raise OSError

    stream = Terminal()
    bar = runner.Progress(100.0, stream=stream)
    bar.update(1.0)
    bar.update(40.0)
    bar.close()                  # as the run does before "ca-river: interrupted; ..."
    text = stream.getvalue()
    assert "t = 40.0 / 100.0 s" in text and text.endswith("\n")
