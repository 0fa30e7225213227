"""diffbot.dcmotor's number parser agrees with the command line's, string by string.

The reference is what ``diffbot ... --set NAME=TEXT`` accepts:
``analytic.overrides.parse_assignments`` (``str.strip()``, then ``float()``), then
the field's range in ``analytic.Params``. The C parser
(``diffbot_dcmotor_parse_attribute``, the function ``configure()`` calls for
every numeric attribute) must accept the same strings with the bit-identical
double, and reject the others. Fuzzed with hypothesis (fixed seed, no example
database), over ASCII without NUL: a C string cannot hold NUL, and non-ASCII
is refused by design (Python's float() takes Unicode digits and spaces, which
the C side would need Unicode tables for; see test_non_ascii_is_refused).

The last test builds the plugin with AddressSanitizer and UBSan and runs a
corpus through it in a subprocess that preloads the ASan runtime.
"""

from __future__ import annotations

import ctypes
import json
import os
import random
import shutil
import struct
import subprocess
import sys
from pathlib import Path

import mujoco
import pytest
from hypothesis import HealthCheck, given, seed, settings
from hypothesis import strategies as st

from analytic import PAPER
from analytic.overrides import parse_assignments
from analytic.params import ParameterError, describe
from diffbot_mj import native

ROOT = Path(__file__).resolve().parent.parent
SEED = 20261215
#: plugin attribute -> analytic.Params field
PARAM = {"R": "R", "L": "L", "K": "K", "R_z": "R_z", "U0": "U_0", "k_v": "k_v", "k_omega": "k_omega"}
#: what str.strip() removes among ASCII characters
ASCII_SPACE = "".join(chr(c) for c in range(1, 128) if chr(c).isspace())


def cli_value(attr: str, text: str) -> float | None:
    """The value the command line takes for ``--set <param>=<text>``, None if it refuses it."""
    name = PARAM[attr]
    try:
        v = parse_assignments([f"{name}={text}"])[name]
        PAPER.replace(**{name: v})
    except ParameterError:
        return None
    return v


class CParser:
    """ctypes view of the plugin library's exported configuration checks."""

    def __init__(self, lib: Path):
        h = ctypes.CDLL(str(lib))
        f = h.diffbot_dcmotor_parse_attribute
        f.argtypes = [ctypes.c_char_p, ctypes.c_char_p, ctypes.POINTER(ctypes.c_double), ctypes.c_char_p,
                      ctypes.c_size_t]
        f.restype = ctypes.c_int
        self._f = f
        self._buf = ctypes.create_string_buffer(2048)

    def __call__(self, attr: str, text: str) -> tuple[int, float | None, str]:
        v = ctypes.c_double(float("nan"))
        st_ = self._f(attr.encode(), text.encode("utf-8"), ctypes.byref(v), self._buf, len(self._buf))
        return st_, (v.value if st_ == 0 else None), self._buf.value.decode("utf-8", "replace")


@pytest.fixture(scope="module")
def cparse() -> CParser:
    return CParser(native.load())


def bits(x: float) -> bytes:
    return struct.pack("<d", x)


# --------------------------------------------------------------------------- strategies

SPACE = st.text(st.sampled_from(ASCII_SPACE), max_size=3)
DIGITS = st.text(st.sampled_from("0123456789"), min_size=1, max_size=25)
SIGN = st.sampled_from(["", "+", "-"])


@st.composite
def underscored(draw, digits=DIGITS):
    """Digits, some with underscores put in (a valid 1_000 or an invalid 1__0, _1, 1_)."""
    d = draw(digits)
    out = []
    for ch in d:
        out.append(ch)
        k = draw(st.integers(0, 12))
        if k == 0:
            out.append("_")
        elif k == 1:
            out.append("__")
    s = "".join(out)
    return draw(st.sampled_from([s, "_" + s, s]))


@st.composite
def decimal_like(draw):
    """Strings on the edge of the decimal float grammar."""
    mant = draw(st.sampled_from(["i", "i.", "i.f", ".f", ".", ""]))
    mant = mant.replace("i", draw(underscored())).replace("f", draw(underscored()))
    exp = draw(st.sampled_from(["", "e", "E", "e+", "E-"]))
    if exp and draw(st.booleans()):
        exp += draw(st.one_of(underscored(), st.sampled_from(["999", "-999", "308", "-324", "0400"])))
    return draw(SPACE) + draw(SIGN) + mant + exp + draw(SPACE)


def float_text(x: float) -> st.SearchStrategy[str]:
    return st.sampled_from([repr(x), f"{x:.17e}", f"{x:.3e}", f"{x:f}", f"{x:.30f}", f"{x:E}", f"{x:g}",
                            repr(x).upper(), repr(x).replace("e", "e0")])


NUMBER_CHARS = "0123456789_.eE+-xXabcdfinINFtyAN ,;\t\n\v\f\r\x1c\x1d\x1e\x1f"
STRINGS = st.one_of(
    decimal_like(),
    st.floats(allow_nan=True, allow_infinity=True).flatmap(float_text),
    st.builds(lambda a, b, c: a + b + c, SPACE, st.floats(allow_nan=True).flatmap(float_text), SPACE),
    st.text(st.sampled_from(NUMBER_CHARS), max_size=16),
    st.text(st.characters(min_codepoint=1, max_codepoint=127), max_size=16),
    st.sampled_from(["0x10", "0X1p4", "0b1", "0o7", "1e999", "-1e999", "1e-400", "4.9e-324", "2.4703282292062328e-324",
                     "inf", "-Infinity", "+nan", "NaN", "infinity ", "1,5", "1.5.", "1e5.5", "0", "-0",
                     "+0.0", "00012", "1_000", "1__0", "1_", "_1", "1e1_0", "1e_1", "0_0.0_1", "  2  ", "\x1c2\x1f"]),
    # long digit strings: past the parser's on-stack buffer, and digits beyond double precision
    st.builds(lambda i, f: i + "." + f, st.text(st.sampled_from("0123456789"), min_size=1, max_size=40),
              st.text(st.sampled_from("0123456789"), min_size=30, max_size=400)),
)
ATTRS = st.sampled_from(sorted(PARAM))


#: The short version of benchmarks/study_plugin_parse.py (40000 strings of the same strategies and seed, every
#: outcome counted). A class of strings the two parsers disagree on, drawn at a rate p by these strategies, is
#: found by N strings with probability 1 - (1 - p)^N: here 0.95 at p = 0.003 (at p = 0.001: 0.63; 4000 strings
#: took that to 0.98 for about 8 s more of a worker under coverage). Measured with the study: of 4000 strings
#: 1243 accepted by both with the same bits and 2757 refused by both; of 40000, 12669 and 27331, none disagreeing
#: (64 s, load 2.3).
PARSE_EXAMPLES = 1000


@seed(SEED)
@settings(max_examples=PARSE_EXAMPLES, database=None, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(attr=ATTRS, text=STRINGS)
def test_c_parser_agrees_with_the_command_line(cparse, attr, text):
    want = cli_value(attr, text)
    status, got, msg = cparse(attr, text)
    if want is None:
        assert status != 0, f"C accepted {text!r} for {attr} ({got!r}); the command line refuses it"
        # the message names the attribute, the value and the allowed range
        assert f"config attribute {attr} = '{text}'" in msg and "(allowed: " in msg
    else:
        assert status == 0, f"C refused {text!r} for {attr}: {msg}; the command line takes {want!r}"
        assert bits(got) == bits(want), (text, got, want)


@pytest.mark.parametrize("attr", sorted(PARAM))
def test_range_and_unit_words_are_the_python_sides(cparse, attr):
    # the same "(allowed: ...)" words as analytic.params for that field
    allowed = {row["name"]: row["range"] for row in describe()}[PARAM[attr]]
    status, _, msg = cparse(attr, "-1")
    assert status == 4 and f"(allowed: {allowed}," in msg, msg
    # and the Python side refuses -1 for this field too
    with pytest.raises(ParameterError, match="outside its range"):
        PAPER.replace(**{PARAM[attr]: -1.0})


@pytest.mark.parametrize("text, status, why", [
    ("0x10", 1, "is not a number"),
    ("1e999", 2, "is not finite"),
    ("-inf", 2, "is not finite"),
    ("nan", 2, "is not finite"),
    ("", 1, "is not a number"),
    ("   ", 1, "is not a number"),
    ("2 ohm", 1, "is not a number"),
    ("0", 4, "is outside its range"),
    ("1e-400", 4, "is outside its range"),   # underflows to 0, like float()
])
def test_named_rejections(cparse, text, status, why):
    s, _, msg = cparse("R", text)
    assert s == status and why in msg, msg
    assert cli_value("R", text) is None


@pytest.mark.parametrize("text", ["١٠", "\u20032", "2\xa0", "２"])
def test_non_ascii_is_refused(cparse, text):
    # Python's float() takes these (Unicode digits and spaces); neither the plugin
    # nor the command line does: an MJCF number is ASCII, and a Unicode table in C
    # would drift from Python's.
    s, _, msg = cparse("R", text)
    assert s == 3 and "is not ASCII" in msg
    assert cli_value("R", text) is None


LOCALE_RUN = r"""
import ctypes, ctypes.util, locale, sys
from diffbot_mj import native
sys.path.insert(0, sys.argv[1])
from test_plugin_parse import CParser
locale.setlocale(locale.LC_NUMERIC, "de_DE.UTF-8")
assert locale.localeconv()["decimal_point"] == ",", locale.localeconv()
libc = ctypes.CDLL(ctypes.util.find_library("c"))
libc.strtod.restype = ctypes.c_double
libc.strtod.argtypes = [ctypes.c_char_p, ctypes.c_void_p]
# the locale is in effect for the C library: plain strtod reads a decimal comma
print("strtod", libc.strtod(b"1,5", None), libc.strtod(b"1.5", None))
p = CParser(native.load())
print("plugin", p("R", "1.5")[:2], p("R", "1,5")[0])
"""


def test_locale_does_not_change_the_parse(tmp_path):
    # a process whose LC_NUMERIC has a decimal comma must not make "1,5" a number or "1.5" junk
    localedef = shutil.which("localedef")
    if localedef is None or not Path("/usr/share/i18n/locales/de_DE").exists():
        pytest.skip("cannot make a decimal-comma locale: no localedef or no /usr/share/i18n/locales/de_DE")
    locdir = tmp_path / "locales"
    locdir.mkdir()
    r = subprocess.run([localedef, "-i", "de_DE", "-f", "UTF-8", str(locdir / "de_DE.UTF-8")],
                       capture_output=True, text=True)
    assert (locdir / "de_DE.UTF-8").is_dir(), r.stdout + r.stderr
    r = subprocess.run([sys.executable, "-c", LOCALE_RUN, str(ROOT / "tests")], capture_output=True, text=True,
                       env={**os.environ, "LOCPATH": str(locdir)}, cwd=tmp_path, timeout=120)
    assert r.returncode == 0, r.stderr
    assert "strtod 1.5 1.0" in r.stdout, r.stdout          # the locale is really in effect
    assert "plugin (0, 1.5) 1" in r.stdout, r.stdout       # the plugin parses as in the C locale


# --------------------------------------------------------------------------- the same through MuJoCo

def _robot_spec(cfg: dict[str, str]) -> mujoco.MjSpec:
    from test_plugin_config import robot_xml

    return mujoco.MjSpec.from_string(robot_xml(cfg))


@seed(SEED)
@settings(max_examples=150, database=None, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(attr=ATTRS, text=STRINGS.filter(lambda s: s != ""))
def test_compiling_a_model_uses_the_same_parser(cparse, attr, text):
    # MjSpec carries the string unchanged to the plugin (XML would normalize some whitespace)
    from test_plugin_config import GOOD

    spec = _robot_spec(GOOD)
    spec.plugins[0].config = {**GOOD, attr: text}
    status, value, msg = cparse(attr, text)
    if status == 0:
        try:
            spec.compile()
        except ValueError as e:
            # a valid number can still make the current loop unstable at the model's timestep (Euler here)
            num = {k: float(v) for k, v in GOOD.items() if k in ("R", "L", "R_z")} | {attr: value}
            z = spec.option.timestep * (num["R"] + 2 * num["R_z"]) / num["L"]
            assert attr in num and z >= 2 and "makes the current loop unstable" in str(e), str(e)
    else:
        with pytest.raises(ValueError) as e:
            spec.compile()
        assert msg in str(e.value)


# --------------------------------------------------------------------------- AddressSanitizer + UBSan

def corpus(n: int, rng: random.Random) -> list[str]:
    """Strings for the sanitizer run: fixed edge cases and random ones from the same alphabet."""
    out = ["", " ", "0x10", "1e999", "1e-400", "inf", "nan", "1_0", "1__0", "." * 300, "9" * 5000,
           "0." + "0" * 3000 + "1", "1" * 63, "1" * 64, "1" * 65, "-" + "_" * 70, "e" * 100]
    alphabet = NUMBER_CHARS
    while len(out) < n:
        k = rng.randrange(0, 80) if rng.random() < 0.9 else rng.randrange(60, 600)
        out.append("".join(rng.choice(alphabet) for _ in range(k)))
    return out


SANITIZED_RUN = r"""
import ctypes, json, struct, sys
import mujoco
sys.path.insert(0, sys.argv[2])
from diffbot_mj import native
from test_plugin_parse import CParser
from test_plugin_config import GOOD, robot_xml
lib = native.load()
assert lib == __import__("pathlib").Path(sys.argv[3]), lib
cases = json.load(open(sys.argv[1]))
parse = CParser(lib)
bad = 0
for attr, text, want in cases:
    status, got, msg = parse(attr, text)
    ok = (status != 0) if want is None else (status == 0 and struct.pack("<d", got) == struct.pack("<d", want))
    bad += not ok
# the model paths: good and bad configurations, mjData made, copied, stepped, destroyed
for cfg in (GOOD, {**GOOD, "R": "0x10"}, {**GOOD, "L": "1e-9"}, {**GOOD, "site": "nowhere"},
            {**GOOD, "k_v": "9" * 3000}):
    try:
        m = mujoco.MjModel.from_xml_string(robot_xml(cfg))
    except ValueError:
        continue
    d = mujoco.MjData(m)
    d.ctrl[:] = [0.5, -1.0]
    for _ in range(200):
        mujoco.mj_step(m, d)
    d2 = mujoco.MjData(m)
    mujoco.mj_copyData(d2, m, d)
    m.opt.integrator = mujoco.mjtIntegrator.mjINT_RK4
    mujoco.mj_step(m, d2)
    del d, d2
maps = open("/proc/self/maps").read()
assert "libasan" in maps and "libubsan" in maps, "the sanitizer runtimes are not in this process"
print("MISMATCHES", bad, "OF", len(cases))
"""


def _asan_runtime() -> str | None:
    cc = shutil.which("gcc") or shutil.which("cc")
    if not cc:
        return None
    r = subprocess.run([cc, "-print-file-name=libasan.so"], capture_output=True, text=True)
    path = r.stdout.strip()
    return os.path.realpath(path) if r.returncode == 0 and os.path.isabs(path) and os.path.exists(path) else None


def test_parser_and_model_paths_under_address_and_ub_sanitizer(tmp_path):
    cmake, asan = shutil.which("cmake"), _asan_runtime()
    if cmake is None:
        pytest.skip("no cmake on PATH to build the sanitized plugin")
    if asan is None:
        pytest.skip("the C compiler has no AddressSanitizer runtime (gcc -print-file-name=libasan.so)")
    build = tmp_path / "build"
    mjdir = Path(mujoco.__file__).resolve().parent
    cfg = subprocess.run([cmake, "-S", str(ROOT / "native"), "-B", str(build), f"-DMUJOCO_PACKAGE_DIR={mjdir}",
                          "-DDIFFBOT_SANITIZE=address,undefined", "-DCMAKE_BUILD_TYPE=RelWithDebInfo"],
                         capture_output=True, text=True)
    if cfg.returncode != 0 and "sanitize" in (cfg.stdout + cfg.stderr).lower():
        pytest.skip(f"the toolchain cannot build with -fsanitize=address,undefined: {cfg.stderr[-500:]}")
    assert cfg.returncode == 0, cfg.stdout + cfg.stderr
    b = subprocess.run([cmake, "--build", str(build)], capture_output=True, text=True)
    assert b.returncode == 0, b.stdout + b.stderr
    lib = build / native.LIBRARY_NAME
    assert lib.is_file() and (build / native.BUILD_INFO).is_file()

    rng = random.Random(SEED)
    texts = corpus(3000, rng)
    cases = [(attr, t, cli_value(attr, t)) for t in texts for attr in (rng.choice(sorted(PARAM)),)]
    cfile = tmp_path / "corpus.json"
    cfile.write_text(json.dumps(cases))
    env = dict(os.environ)
    env.update({
        "LD_PRELOAD": asan,
        native.ENV_LIBRARY: str(lib),
        # CPython's allocations are not freed at exit by design: leaks are not what this looks for
        "ASAN_OPTIONS": "detect_leaks=0:abort_on_error=1:halt_on_error=1",
        "UBSAN_OPTIONS": "halt_on_error=1:print_stacktrace=1",
    })
    r = subprocess.run([sys.executable, "-c", SANITIZED_RUN, str(cfile), str(ROOT / "tests"), str(lib)],
                       capture_output=True, text=True, env=env, cwd=tmp_path, timeout=600)
    assert "Sanitizer" not in r.stderr and "runtime error" not in r.stderr, r.stderr[-4000:]
    assert r.returncode == 0, r.stderr[-4000:]
    assert f"MISMATCHES 0 OF {len(cases)}" in r.stdout, r.stdout
    assert sorted(p.name for p in tmp_path.iterdir()) == ["build", "corpus.json"]  # nothing stray
