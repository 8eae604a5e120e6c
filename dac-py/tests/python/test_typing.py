"""The package is typed: its stubs (`_core.pyi`) and `py.typed` ship, a
strict type checker accepts the package and its examples, and catches a
wrong call; every public name has its docstring for help()."""

import pathlib
import subprocess
import sys
import textwrap

import dac_rs

ROOT = pathlib.Path(__file__).resolve().parents[3]
PACKAGE = pathlib.Path(dac_rs.__file__).parent


def mypy(*args, cwd):
    return subprocess.run(
        [sys.executable, "-m", "mypy", "--strict", "--no-incremental", *args],
        cwd=cwd, capture_output=True, text=True,
    )


def test_the_stubs_ship_with_the_package():
    assert (PACKAGE / "py.typed").is_file() and (PACKAGE / "_core.pyi").is_file()


def test_mypy_strict_accepts_the_package_and_its_examples(tmp_path):
    out = mypy("-p", "dac_rs", cwd=tmp_path)
    assert out.returncode == 0, out.stdout + out.stderr
    examples = sorted(str(p) for p in (ROOT / "examples" / "python").glob("*.py"))
    assert len(examples) >= 2
    out = mypy(*examples, cwd=tmp_path)
    assert out.returncode == 0, out.stdout + out.stderr


def test_mypy_sees_the_native_types(tmp_path):
    # Without the stubs every name of dac_rs._core is Any and this passes.
    (tmp_path / "wrong.py").write_text(textwrap.dedent("""
        import dac_rs
        agent = dac_rs.Agent("dac", "17", 6)
        size: str = agent.batch_size
        dac_rs.train({"task": "pendulum"}, "run", progress="no")
    """))
    out = mypy("wrong.py", cwd=tmp_path)
    assert out.returncode == 1
    assert 'Argument 2 to "Agent" has incompatible type "str"; expected "int"' in out.stdout, out.stdout
    assert 'Incompatible types in assignment (expression has type "int", variable has type "str")' in out.stdout
    assert 'Argument "progress" to "train" has incompatible type "str"; expected "bool"' in out.stdout


def test_every_public_name_has_a_docstring():
    for name in dac_rs.__all__:
        if name == "__version__":
            continue
        obj = getattr(dac_rs, name)
        assert obj.__doc__ and len(obj.__doc__.strip()) > 20, name
    for cls in (dac_rs.Agent, dac_rs.ReplayBuffer, dac_rs.DmcEnv, dac_rs.DmcVectorEnv):
        for attr in dir(cls):
            if attr.startswith("_"):
                continue
            member = getattr(cls, attr)
            if callable(member) or isinstance(member, property):
                assert member.__doc__ and member.__doc__.strip(), f"{cls.__name__}.{attr}"
    assert "Trains a fresh run" in dac_rs.train.__doc__


def test_the_stubs_match_the_native_module(tmp_path):
    # mypy's stubtest compares every stub signature with the runtime's.
    # Only its newest check (PEP 800's @disjoint_base, which typing on
    # Python 3.9 cannot spell) is left unmet.
    out = subprocess.run(
        [sys.executable, "-m", "mypy.stubtest", "dac_rs._core", "--ignore-missing-stub"],
        cwd=tmp_path, capture_output=True, text=True,
    )
    errors = [line for line in out.stdout.splitlines() if line.startswith("error:")]
    assert all("disjoint base" in e for e in errors), out.stdout
