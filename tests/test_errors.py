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
