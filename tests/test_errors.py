"""SomgenError: the one-line message, and its journey from a worker process back to the CLI."""
import pickle
from concurrent.futures import ProcessPoolExecutor

import pytest

from somgen import SomgenError


def _fail(path: str) -> None:
    raise SomgenError(path, "is broken", "fix it")


def test_line_format():
    assert SomgenError("a.h5", "is broken", "fix it").line() == "a.h5: is broken; fix it"
    assert SomgenError(None, "bad option").line() == "bad option"


def test_pickle_round_trip():
    err = pickle.loads(pickle.dumps(SomgenError("a.h5", "is broken", "fix it")))
    assert (err.path, err.what, err.todo, str(err)) == ("a.h5", "is broken", "fix it", "a.h5: is broken; fix it")


def test_error_in_worker_process_reaches_parent():
    with ProcessPoolExecutor(1) as pool:
        with pytest.raises(SomgenError, match="x.h5: is broken; fix it"):
            pool.submit(_fail, "x.h5").result()


def test_library_errors_are_also_python_errors(tmp_path):
    from somgen import read_som
    from somgen.episodes.io import read_episodes
    from somgen.errors import SomgenError
    from somgen.scene.load import load_scene
    from somgen.stages import check_jobs

    for call in (lambda: read_som(tmp_path / "missing.h5"), lambda: load_scene(tmp_path / "missing.glb"),
                 lambda: read_episodes(tmp_path / "missing.json.gz")):
        with pytest.raises(FileNotFoundError) as info:
            call()
        assert isinstance(info.value, SomgenError) and "missing" in info.value.line()
    with pytest.raises(ValueError, match="jobs must be"):
        check_jobs(0)
