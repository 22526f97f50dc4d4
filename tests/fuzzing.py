"""What the fuzz tests (tests/test_fuzz_*.py) share: their Hypothesis settings, the random
TOML and CSV they write.

The default suite runs a few examples of each, derandomized (the same ones every time, no
example database written).  A longer run is one command; it draws fresh examples and keeps
Hypothesis' database (``.hypothesis/``) so that a failure replays:

    SHEETSTEER_FUZZ_EXAMPLES=500 pytest -m fuzz -p no:cacheprovider

``SHEETSTEER_FUZZ_EXAMPLES`` scales every fuzz test's example count (the command-line
fuzzer's own default is the smallest, its examples run whole commands).
"""

from __future__ import annotations

import json
import math
import os

from hypothesis import HealthCheck, settings
from hypothesis import strategies as st

from sheetsteer.scenario import flat_keys

#: examples per fuzz test in a long run, or None for each test's default
LONG_RUN = int(os.environ["SHEETSTEER_FUZZ_EXAMPLES"]) if os.environ.get(
    "SHEETSTEER_FUZZ_EXAMPLES") else None


def fuzz_settings(default_examples: int) -> settings:
    """Hypothesis settings of a fuzz test: ``default_examples`` in the default suite."""
    if LONG_RUN is None:
        return settings(max_examples=default_examples, derandomize=True, database=None,
                        deadline=None, suppress_health_check=[HealthCheck.too_slow])
    return settings(max_examples=LONG_RUN, deadline=None,
                    suppress_health_check=[HealthCheck.too_slow])


#: every flat parameter and its group (the table it may sit in)
KEYS = flat_keys()
GROUPS = sorted({g for g in KEYS.values() if g})
#: the string values the parameters take (choices), so that legal values are drawn too
CHOICE_WORDS = ["rigid", "compliant", "ideal", "edges", "ekf", "luenberger", "counts",
                "window", "edge_timing", "paper", "optimal", "jump-first", "flow-first",
                "fast", "reference", ""]

#: numbers a user (or a typo) may write: ordinary, edge, huge, tiny, non-finite
NUMBERS = st.one_of(
    st.integers(-3, 3),
    st.integers(-(2**63), 2**63 - 1),
    st.floats(allow_nan=True, allow_infinity=True),
    st.sampled_from([0.0, -0.0, 1e-300, 5e-324, 1e300, 0.5, 2.0, 10.0, 2000.0, 1e5]),
)


def key_names() -> st.SearchStrategy[str]:
    """Parameter names: real ones mostly, a near miss or a made-up name sometimes."""
    real = st.sampled_from(sorted(KEYS))
    return st.one_of(real, real, real,
                     real.map(lambda k: k[:-1]), real.map(lambda k: k + "x"),
                     st.from_regex(r"[A-Za-z_][A-Za-z0-9_-]{0,12}", fullmatch=True))


def values(depth: int = 1) -> st.SearchStrategy:
    """A TOML value of any type a file can hold."""
    leaf = st.one_of(NUMBERS, NUMBERS, st.booleans(), st.sampled_from(CHOICE_WORDS),
                     st.text(st.characters(codec="utf-8", exclude_categories=["Cs"]),
                             max_size=8),
                     st.datetimes().map(lambda d: d.replace(microsecond=0)),
                     st.dates(), st.times().map(lambda t: t.replace(microsecond=0)))
    if depth <= 0:
        return leaf
    return st.one_of(leaf, leaf, leaf, st.lists(values(depth - 1), max_size=3),
                     st.dictionaries(key_names(), values(depth - 1), max_size=2))


def toml_value(v) -> str:
    """``v`` written as a TOML value (inline arrays and tables)."""
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, int):
        return str(v)
    if isinstance(v, float):
        if math.isnan(v):
            return "nan"
        if math.isinf(v):
            return "inf" if v > 0 else "-inf"
        return repr(v)
    if isinstance(v, str):
        return json.dumps(v, ensure_ascii=False)
    if isinstance(v, list):
        return "[" + ", ".join(toml_value(x) for x in v) + "]"
    if isinstance(v, dict):
        return "{" + ", ".join(f"{toml_key(k)} = {toml_value(x)}" for k, x in v.items()) + "}"
    return v.isoformat()  # datetime, date, time


def toml_key(k: str) -> str:
    return k if k.replace("_", "").replace("-", "").isalnum() and k.isascii() else json.dumps(k)


def toml_names(text: str) -> set[str]:
    """Every key and table name of a TOML text, at any depth (none if it is not TOML)."""
    import tomllib

    try:
        doc = tomllib.loads(text)
    except (tomllib.TOMLDecodeError, UnicodeDecodeError):
        return set()
    names: set[str] = set()

    def walk(v):
        if isinstance(v, dict):
            for k, x in v.items():
                names.add(k)
                walk(x)
        elif isinstance(v, list):
            for x in v:
                walk(x)

    walk(doc)
    return names


def _defaults() -> dict:
    from sheetsteer.scenario import paper_scenario

    return paper_scenario().flat()


@st.composite
def near_default(draw, key: str):
    """A value of ``key``'s own type near its default (so that whole scenarios are valid
    often enough to try the checks between parameters), or any value."""
    d = _defaults().get(key)
    if isinstance(d, bool):
        return draw(st.booleans())
    if isinstance(d, int):
        return draw(st.sampled_from([0, 1, 2, -1, d, 2 * d, d // 2, d + 1]))
    if isinstance(d, float):
        return d * draw(st.sampled_from([1.0, 1.0, 0.5, 2.0, 0.9, 1.1, 0.0, -1.0, 10.0]))
    if isinstance(d, str):
        return draw(st.sampled_from(CHOICE_WORDS))
    return draw(values(0))


@st.composite
def key_values(draw, depth: int = 1) -> dict:
    """Keys and values: a real key mostly gets a value of its type near its default."""
    out = {}
    for k in draw(st.lists(key_names(), max_size=4, unique=True)):
        near = k in KEYS and draw(st.integers(0, 3)) > 0
        out[k] = draw(near_default(k) if near else values(depth))
    return out


@st.composite
def config_texts(draw) -> str:
    """A TOML config's text: top-level keys, keys in their own group's table or in another,
    unknown tables, values of every type; now and then broken text."""
    if draw(st.integers(0, 9)) == 0:  # not TOML at all, or cut short
        return draw(st.text(max_size=40))
    top = draw(key_values())
    tables = draw(st.dictionaries(
        st.one_of(st.sampled_from([*GROUPS, "scenario"]),
                  st.from_regex(r"[a-z]{1,8}", fullmatch=True)),
        key_values(0), max_size=2))
    lines = [f"{toml_key(k)} = {toml_value(v)}" for k, v in top.items()]
    for name, body in tables.items():
        if name in top:
            continue  # a key and a table of one name: not TOML, drawn above already
        lines.append(f"[{toml_key(name)}]")
        lines += [f"{toml_key(k)} = {toml_value(v)}" for k, v in body.items()]
    return "\n".join(lines) + "\n"


#: a CSV cell a user's spreadsheet may hold
CELLS = st.one_of(
    NUMBERS.map(repr), st.integers(-5, 5).map(str),
    st.sampled_from(["", "nan", "NaN", "inf", "-inf", "1e400", "true", "false", "x",
                     "2024-01-01", "1,5", '"3"', " 2 ", "0x10", "1_000"]),
    st.text(st.characters(codec="utf-8", exclude_categories=["Cs"]), max_size=5),
)


@st.composite
def cases_csv_texts(draw) -> tuple[str, list[str]]:
    """A cases CSV (text) and its column names: real case parameters mostly, with run_id,
    duplicates, made-up names, ragged rows, sometimes no rows at all."""
    from sheetsteer.studies.sweep import case_keys

    col = st.one_of(st.sampled_from(sorted(case_keys())), st.just("run_id"), key_names())
    cols = draw(st.lists(col, min_size=1, max_size=4))
    n = draw(st.integers(0, 4))
    rows = []
    for _ in range(n):
        width = len(cols) + draw(st.sampled_from([0, 0, 0, 0, -1, 1]))
        rows.append([draw(CELLS) for _ in range(max(width, 0))])
    text = "\n".join(",".join(r) for r in [cols, *rows])
    return text + draw(st.sampled_from(["\n", "", "\n\n"])), cols
