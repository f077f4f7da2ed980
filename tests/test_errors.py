"""SomgenError: the one-line message, and its journey from a worker process back to the CLI."""
import os
import pickle
import subprocess
import sys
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


def test_params_survive_pickling():
    err = pickle.loads(pickle.dumps(SomgenError("a.h5", "exists", "pass overwrite=True", ("overwrite",))))
    assert err.params == ("overwrite",) and err.line() == "a.h5: exists; pass overwrite=True"


def test_the_cli_renders_the_parameters_an_error_names_as_flags():
    from somgen.translate import cli_line

    err = SomgenError("floor/som.h5", "floor 'x' is not a floor number", "give floor='all' or floor=N; pass overwrite=True, "
                      "raise `max_memory`, use e.g. min_area_cells=16 or headings=0,30,60",
                      ("floor", "overwrite", "max_memory", "min_area_cells", "headings"))
    assert "--" not in str(err)
    assert cli_line(err) == ("floor/som.h5: floor 'x' is not a floor number; give --floor all or --floor N; pass --overwrite, "
                             "raise --max-memory, use e.g. --min-area 16 or --headings 0,30,60")
    # only the listed parameters, and never inside the path or another name
    other = SomgenError("out/floor_0", "no navigable area on floor 0", "use up='y' (floor_map unchanged)", ("up",))
    assert cli_line(other) == "out/floor_0: no navigable area on floor 0; use --up y (floor_map unchanged)"


def test_a_library_refusal_speaks_python_and_the_cli_says_the_flag(tmp_path, capsys):
    from cli_helpers import run_cli

    from somgen.scene.synth import synth_house

    with pytest.raises(SomgenError) as info:
        synth_house(seed=0, out=tmp_path / "house.txt")
    assert str(info.value) == f"{tmp_path / 'house.txt'}: the output must be a .glb file; give out=DIR/NAME.glb"
    code, _, err = run_cli(capsys, "synth", "--out", tmp_path / "house.txt")
    assert code == 1
    assert err == f"somgen: error: {tmp_path / 'house.txt'}: the output must be a .glb file; give --out DIR/NAME.glb\n"


def _error_calls():
    """Every ``...Error(...)``/``fail(...)`` call in the library (not the CLI layer) with its string parts."""
    import ast
    from pathlib import Path

    import somgen

    root = Path(somgen.__file__).parent
    cli_layer = {"cli.py", "options.py", "translate.py"}
    for path in sorted(root.rglob("*.py")):
        rel = path.relative_to(root).as_posix()
        if rel in cli_layer:
            continue
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.Call) and getattr(node.func, "id", getattr(node.func, "attr", "")).endswith("Error"):
                texts = [n.value for a in node.args[1:3] for n in ast.walk(a)
                         if isinstance(n, ast.Constant) and isinstance(n.value, str)]
                params = [n.value for a in node.args[3:4] for n in ast.walk(a)
                          if isinstance(n, ast.Constant) and isinstance(n.value, str)]
                yield f"{rel}:{node.lineno}", " ".join(texts), params


def test_library_error_messages_name_no_cli_flag():
    import re

    flagged = [where for where, text, _ in _error_calls() if re.search(r"(?<![\w-])--[a-z]", text)]
    assert flagged == []


def test_every_parameter_an_error_lists_is_named_in_its_message():
    import re

    bad = [(where, p) for where, text, params in _error_calls() for p in params
           if not re.search(rf"(?<![\w.]){p}=|`{p}`", text)]
    assert bad == []


def test_first_of_is_the_one_listing_of_failures_and_missing_things():
    from somgen.errors import first_of

    names = [f"n{k}" for k in range(7)]
    assert first_of(names) == "n0; n1; n2; n3; n4 and 2 more"
    assert first_of(names[:5]) == "n0; n1; n2; n3; n4"
    assert first_of(names, 2, ", ") == "n0, n1 and 5 more"
    assert first_of([]) == ""


def test_fingerprints_do_not_import_the_task_runner():
    """first_of lives beside the errors: the fingerprint module imports neither the runner nor tqdm."""
    code = "import sys, somgen.fingerprint; print(sorted({'somgen.stages', 'tqdm'} & set(sys.modules)))"
    env = {**os.environ, "PYTHONPATH": os.pathsep.join(sys.path)}
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True, env=env)
    assert out.stdout.strip() == "[]"
