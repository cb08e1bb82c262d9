"""The one atomic writer: the mode a plain open() gives, all-or-nothing output, faithful content."""

import os
import stat

import numpy as np
import pytest

from tactile import files


@pytest.fixture(params=[0o022, 0o027, 0o002])
def umask(request):
    """Run under a umask that tells 0600 (mkstemp), 0644 (a hard-coded chmod) and the right mode apart."""
    previous = os.umask(request.param)
    yield request.param
    os.umask(previous)


def plain_open_mode(directory, name="plain.txt") -> int:
    path = directory / name
    with open(path, "w") as stream:
        stream.write("x")
    return stat.S_IMODE(path.stat().st_mode)


def writers(tmp_path):
    """(name, function writing a file at the given path) for every writer in tactile.files."""
    import matplotlib

    matplotlib.use("Agg")
    from matplotlib import pyplot as plt

    def figure(path):
        fig, axes = plt.subplots()
        axes.plot([0, 1], [1, 0])
        files.save_figure_atomic(fig, path, dpi=40)
        plt.close(fig)

    return [
        ("text", lambda p: files.write_text_atomic(p, "hello\n")),
        ("bytes", lambda p: files.write_bytes_atomic(p, b"\x00\x01")),
        ("json", lambda p: files.write_json_atomic(p, {"a": 1})),
        ("npy", lambda p: files.write_npy_atomic(p, np.arange(3))),
        ("torch", lambda p: files.write_torch_atomic(p, {"w": __import__("torch").ones(2)})),
        ("png", lambda p: files.write_png_atomic(p, np.zeros((4, 5, 3), np.uint8))),
        ("figure", figure),
    ]


@pytest.mark.parametrize("kind", ["text", "bytes", "json", "npy", "torch", "png", "figure"])
def test_written_file_has_the_mode_of_a_plain_open(tmp_path, umask, kind):
    write = dict(writers(tmp_path))[kind]
    path = tmp_path / "out" / f"file.{ {'text': 'txt', 'bytes': 'bin', 'json': 'json', 'npy': 'npy', 'torch': 'pt', 'png': 'png', 'figure': 'png'}[kind]}"
    write(path)
    assert stat.S_IMODE(path.stat().st_mode) == plain_open_mode(tmp_path) == 0o666 & ~umask
    assert sorted(p.name for p in path.parent.iterdir()) == [path.name]  # no temporary left


def test_contents_read_back(tmp_path):
    import cv2
    import torch

    files.write_json_atomic(tmp_path / "a.json", {"x": [1, 2]}, indent=1)
    assert (tmp_path / "a.json").read_text() == '{\n "x": [\n  1,\n  2\n ]\n}\n'
    files.write_npy_atomic(tmp_path / "a.npy", np.eye(2))
    np.testing.assert_array_equal(np.load(tmp_path / "a.npy"), np.eye(2))
    files.write_torch_atomic(tmp_path / "a.pt", {"w": torch.arange(4)})
    assert torch.load(tmp_path / "a.pt", weights_only=True)["w"].tolist() == [0, 1, 2, 3]
    image = np.zeros((6, 7, 3), np.uint8)
    image[..., 0] = 200  # red in RGB
    files.write_png_atomic(tmp_path / "a.png", image)
    np.testing.assert_array_equal(cv2.imread(str(tmp_path / "a.png"))[..., ::-1], image)
    with pytest.raises(ValueError, match="image"):
        files.write_png_atomic(tmp_path / "b.png", np.zeros((6, 7, 3)))


def test_a_failed_write_leaves_the_old_file_and_no_temporary(tmp_path):
    target = tmp_path / "kept.json"
    files.write_json_atomic(target, {"old": True})
    with pytest.raises(TypeError):
        files.write_json_atomic(target, {"new": object()})  # not serialisable: fails mid-way
    assert target.read_text() == '{\n  "old": true\n}\n'
    assert [p.name for p in tmp_path.iterdir()] == ["kept.json"]


def test_atomic_directory_replaces_the_folder_whole(tmp_path, umask):
    target = tmp_path / "run"
    with files.atomic_directory(target) as staging:
        (staging / "first.txt").write_text("1")
        (staging / "stale.txt").write_text("1")
    with files.atomic_directory(target) as staging:
        (staging / "first.txt").write_text("2")
    assert sorted(p.name for p in target.iterdir()) == ["first.txt"]  # nothing of the first run mixed in
    assert (target / "first.txt").read_text() == "2"
    assert stat.S_IMODE(target.stat().st_mode) == 0o777 & ~umask
    with pytest.raises(RuntimeError):
        with files.atomic_directory(target) as staging:
            (staging / "first.txt").write_text("3")
            raise RuntimeError("interrupted")
    assert (target / "first.txt").read_text() == "2"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["run"]  # no staging folder left


def test_an_output_set_replaces_its_own_files_keeps_others_and_refuses_folders(tmp_path):
    target = tmp_path / "out"
    with files.replace_output_set(target, ("run_*.txt",)) as staging:
        (staging / "run_a.txt").write_text("1")
        (staging / "run_b.txt").write_text("1")
    (target / "notes.md").write_text("mine")
    with pytest.raises(KeyboardInterrupt):
        with files.replace_output_set(target, ("run_*.txt",)) as staging:
            (staging / "run_a.txt").write_text("2")
            raise KeyboardInterrupt  # Ctrl-C mid-way: the earlier set stays whole
    assert sorted(p.name for p in target.iterdir()) == ["notes.md", "run_a.txt", "run_b.txt"]
    assert (target / "run_a.txt").read_text() == "1"
    with files.replace_output_set(target, ("run_*.txt",)) as staging:
        (staging / "run_a.txt").write_text("3")
    assert sorted(p.name for p in target.iterdir()) == ["notes.md", "run_a.txt"]  # run_b of the earlier run gone
    assert (target / "notes.md").read_text() == "mine" and (target / "run_a.txt").read_text() == "3"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["out"]
    (target / "sub").mkdir()
    with pytest.raises(ValueError, match="holds folders this command did not write \\(sub\\)"):
        with files.replace_output_set(target, ("run_*.txt",)):
            pass


def test_signals_wait_for_a_commit_to_finish():
    import os
    import signal

    # Python's own Ctrl-C handler, also when this run inherited SIGINT ignored (a background
    # shell's children do); the inherited one is put back at the end.
    inherited = signal.signal(signal.SIGINT, signal.default_int_handler)
    try:
        order = []
        with pytest.raises(KeyboardInterrupt):
            with files.deferred_signals():
                os.kill(os.getpid(), signal.SIGINT)
                order.append("commit finished")
        assert order == ["commit finished"]
        assert signal.getsignal(signal.SIGINT) is signal.default_int_handler
    finally:
        signal.signal(signal.SIGINT, inherited)
