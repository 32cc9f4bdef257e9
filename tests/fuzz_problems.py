"""Malformed problem files, by kind, for fuzzing ``ftop validate`` and ``ftop plan``.

:func:`cases` draws a reproducible set (a seed) of files from generators grouped by kind:

- ``encodings``: random bytes, binary headers, UTF-16/32 with and without a BOM, Latin-1,
  invalid UTF-8 sequences, NUL and control characters spliced into a valid file;
- ``structure``: empty and non-mapping documents, missing or mistyped sections, POIs of the
  wrong shape, odd keys and ids, duplicate keys and ids, deep nesting, several documents,
  random deletions (syntax errors);
- ``yaml``: anchors and aliases (harmless, exponential, recursive, undefined), tags of every
  sort, merge keys, complex keys, directives, block scalars;
- ``numbers``: the number forms people write and the ones nobody should (huge digit counts,
  overflowing exponents, tags that lie), in every numeric field;
- ``sizes``: files over the size bound (one sparse), long values, many POIs, many keys.

Every case is a problem file a user could give; whatever it holds, ``ftop`` must answer with
exit 0 or with exit 2 and one line ``ftop <command>: error: <file>...`` (tests/test_fuzz_files.py
checks it; benchmarks/fuzz_problem_files.py runs many more and counts outcomes).
"""

from __future__ import annotations

import os
import random
from collections.abc import Callable
from dataclasses import dataclass

KINDS = ("encodings", "structure", "yaml", "numbers", "sizes")
NUMERIC_FIELDS = ("rate_hz", "v_max", "a_max", "altitude", "radius", "process_noise",
                  "measurement_noise")


@dataclass(frozen=True)
class Case:
    """One file to try: ``content`` bytes, or ``sparse_size`` bytes of zeros (not written)."""

    kind: str
    label: str
    content: bytes = b""
    sparse_size: int = 0


# ----------------------------------------------------------------------------- valid material


def _pois(rng: random.Random, count: int) -> list[dict]:
    return [{"id": f"p{k}", "position": [30.0 * k + rng.uniform(0, 5), rng.uniform(-5, 5), 20.0],
             "radius": rng.choice([5.0, 8.0, 10.0]), "process_noise": round(rng.uniform(0.1, 1), 3),
             "measurement_noise": rng.choice([10.0, 40.0])} for k in range(count)]


def _number_text(value: float) -> str:
    return repr(float(value)) if not float(value).is_integer() else f"{value:.1f}"


def _flow_poi(poi: dict) -> str:
    x, y, z = poi["position"]
    return (f"{{id: {poi['id']}, position: [{x:.3f}, {y:.3f}, {z:.1f}], radius: {poi['radius']}, "
            f"process_noise: {poi['process_noise']}, measurement_noise: "
            f"{poi['measurement_noise']}}}")


def valid_text(rng: random.Random, count: int | None = None) -> str:
    """A small valid problem (2-5 POIs) in flow or block style."""
    pois = _pois(rng, count if count is not None else rng.randint(2, 5))
    lines = ["sampling: {rate_hz: 1.0}", "vehicle: {v_max: 16.0, a_max: 17.3, altitude: 20.0}",
             "pois:"]
    if rng.random() < 0.5:
        lines += [f"  - {_flow_poi(p)}" for p in pois]
    else:
        for p in pois:
            x, y, z = p["position"]
            lines += [f"  - id: {p['id']}", f"    position: [{x:.3f}, {y:.3f}, {z:.1f}]",
                      f"    radius: {p['radius']}", f"    process_noise: {p['process_noise']}",
                      f"    measurement_noise: {p['measurement_noise']}"]
    return "\n".join(lines) + "\n"


def _replace_field(rng: random.Random, text: str, field: str, value: str) -> str:
    """``text`` with the value of one occurrence of ``field:`` replaced by ``value``."""
    starts = [i for i in range(len(text)) if text.startswith(field + ": ", i)
              and (i == 0 or not text[i - 1].isalnum() and text[i - 1] != "_")]
    if not starts:
        return text
    start = rng.choice(starts) + len(field) + 2
    end = start
    depth = 0
    while end < len(text):
        char = text[end]
        if char == "[":
            depth += 1
        elif char == "]":
            if depth == 0:
                break
            depth -= 1
        elif char in ",}\n" and depth == 0:
            break
        end += 1
    return text[:start] + value + text[end:]


def _splice(rng: random.Random, data: bytes, piece: bytes) -> bytes:
    at = rng.randrange(len(data) + 1)
    return data[:at] + piece + data[at:]


# ----------------------------------------------------------------------------- encodings


def _encodings(rng: random.Random) -> Case:
    text = valid_text(rng)
    raw = text.encode()
    choice = rng.randrange(14)
    if choice == 0:
        return Case("encodings", "random bytes", rng.randbytes(rng.randint(1, 3000)))
    if choice == 1:
        header = rng.choice([b"\x89PNG\r\n\x1a\n", b"%PDF-1.7\n", b"\x7fELF\x02\x01",
                             b"PK\x03\x04", b"\x1f\x8b\x08", b"GIF89a"])
        return Case("encodings", "binary file", header + rng.randbytes(rng.randint(0, 2000)))
    if choice == 2:
        codec = rng.choice(["utf-16-le", "utf-16-be", "utf-32-le", "utf-32-be"])
        return Case("encodings", f"{codec} without BOM", text.encode(codec))
    if choice == 3:
        codec = rng.choice(["utf-16", "utf-32"])
        return Case("encodings", f"{codec} with BOM", text.replace("p0", "pé").encode(codec))
    if choice == 4:
        return Case("encodings", "latin-1", text.replace("p1", "pé\xe8").encode("latin-1"))
    if choice == 5:
        bad = rng.choice([b"\xff", b"\xfe", b"\xc0\x80", b"\xed\xa0\x80", b"\xe2\x82",
                          b"\xf4\x90\x80\x80", b"\x80", b"\xf8\x88\x80\x80\x80"])
        return Case("encodings", "invalid UTF-8", _splice(rng, raw, bad))
    if choice == 6:
        return Case("encodings", "NUL byte", _splice(rng, raw, b"\x00" * rng.randint(1, 3)))
    if choice == 7:
        control = bytes([rng.choice([c for c in range(32) if c not in (9, 10, 13)] + [127])])
        return Case("encodings", "control character", _splice(rng, raw, control))
    if choice == 8:
        c1 = chr(rng.randint(0x80, 0x9F)).encode()
        return Case("encodings", "C1 control", _splice(rng, raw, c1))
    if choice == 9:
        return Case("encodings", "CRLF", raw.replace(b"\n", b"\r\n"))
    if choice == 10:
        return Case("encodings", "lone CR", raw.replace(b"\n", b"\r"))
    if choice == 11:
        return Case("encodings", "BOM", rng.choice([b"\xef\xbb\xbf", b"\xef\xbb\xbf" * 2]) + raw)
    if choice == 12:
        odd = rng.choice(["\u2028", "\u2029", "\ufeff", "\ufffe", "\U0010ffff", "\u200b",
                          "\U0001f600"])
        return Case("encodings", "odd code point", _splice(rng, raw, odd.encode()))
    return Case("encodings", "tab indentation", raw.replace(b"    ", b"\t"))


# ----------------------------------------------------------------------------- structure


def _ids(rng: random.Random) -> str:
    return rng.choice(['""', "''", "~", "null", "[a, b]", "{x: 1}", "true", "7", "7.5",
                       "p" * rng.choice([200, 100_000]), '"a\\nb"', '"a\\u0000b"',
                       "'it''s'", '"\\t"', "é", "-", "? x", "|\n  multi\n  line"])


def _structure(rng: random.Random) -> Case:
    text = valid_text(rng)
    choice = rng.randrange(18)
    if choice == 0:
        return Case("structure", "empty or blank", rng.choice([b"", b"\n", b"   \n\t\n",
                                                              b"# comment\n", b"---\n",
                                                              b"...\n", b"--- ~\n"]))
    if choice == 1:
        root = rng.choice(["hello world", "42", "3.5", "true", "[1, 2, 3]", "- a\n- b",
                           "'sampling'", "!!null", "|\n  text", "\"\"", "[]", "{}"])
        return Case("structure", "root not a mapping", (root + "\n").encode())
    if choice == 2:
        section = rng.choice(["sampling", "vehicle", "pois"])
        lines = [ln for ln in text.splitlines() if not ln.startswith(section)]
        if section == "pois":
            lines = [ln for ln in lines if not ln.startswith(" ")]
        return Case("structure", f"missing {section}", ("\n".join(lines) + "\n").encode())
    if choice == 3:
        section = rng.choice(["sampling", "vehicle"])
        value = rng.choice(["[1, 2]", "3", "~", "{}", "''", "[]", "{rate_hz: [1]}"])
        out = "\n".join(f"{section}: {value}" if ln.startswith(section + ":") else ln
                        for ln in text.splitlines())
        return Case("structure", f"{section} mistyped", (out + "\n").encode())
    if choice == 4:
        value = rng.choice(["{a: 1}", "3", "~", "[]", "'pois'", "[1, 2]", "[[], []]",
                            "[~, ~]", "{p0: {id: p0}}"])
        head = text[: text.index("pois:")]
        return Case("structure", "pois mistyped", (head + f"pois: {value}\n").encode())
    if choice == 5:
        value = rng.choice(["[]", "[1]", "[1, 2, 3, 4]", "[[1, 2, 3]]", "'1, 2, 3'", "~",
                            "{x: 1, y: 2, z: 3}", "[1, [2], 3]", "[a, b, c]"])
        return Case("structure", "position shape",
                    _replace_field(rng, text, "position", value).encode())
    if choice == 6:
        return Case("structure", "odd id", _replace_field(rng, text, "id", _ids(rng)).encode())
    if choice == 7:
        key = rng.choice(["Radius", "radius_m", "r", "extra", "id ", "1", "~", "true",
                          "x" * 300, "'radius'", "process-noise"])
        out = text.replace("radius:", f"{key}: 1.0, radius:", 1) if "{id" in text else \
            text.replace("    radius:", f"    {key}: 1.0\n    radius:", 1)
        return Case("structure", "unknown key", out.encode())
    if choice == 8:
        return Case("structure", "duplicate id", text.replace("id: p1", "id: p0").encode())
    if choice == 9:
        field = rng.choice(["radius", "v_max", "rate_hz", "pois", "sampling", "id"])
        if field in ("pois", "sampling"):
            out = text + (f"{field}: []\n" if field == "pois" else "sampling: {rate_hz: 2.0}\n")
        elif field in ("v_max", "rate_hz"):
            out = text.replace(f"{field}: ", f"{field}: 99.0, {field}: ", 1)
        else:
            out = text.replace(f"{field}: ", f"{field}: -5.0, {field}: ", 1) \
                if "{id" in text else text.replace(f"    {field}: ", f"    {field}: -5\n    "
                                                   f"{field}: ", 1)
        return Case("structure", f"duplicate key {field}", out.encode())
    if choice == 10:
        depth = rng.choice([31, 33, 64, 200, 999, 1000, 5000, 100_000])
        if rng.random() < 0.5:
            nested = "[" * depth + "1" + "]" * depth
            out = _replace_field(rng, text, "radius", nested)
        else:
            out = text + "extra:\n" + "".join("  " * (i + 1) + "- \n" for i in range(
                min(depth, 3000)))
        return Case("structure", f"nesting {depth}", out.encode())
    if choice == 11:
        return Case("structure", "several documents",
                    (text + rng.choice(["---\n", "---\n" + text, "...\n---\na: 1\n"])).encode())
    if choice == 12:
        data = bytearray(text.encode())
        for _ in range(rng.randint(1, 6)):
            if data:
                del data[rng.randrange(len(data))]
        return Case("structure", "random deletions", bytes(data))
    if choice == 13:
        data = text.encode()
        for _ in range(rng.randint(1, 4)):
            data = _splice(rng, data, rng.choice([b"[", b"]", b"{", b"}", b":", b"-", b"'",
                                                  b'"', b"&", b"*", b"!", b"|", b">", b"%",
                                                  b"@", b"`", b"#", b",", b"?", b"\n  "]))
        return Case("structure", "random indicators", data)
    if choice == 14:
        lines = text.splitlines()
        rng.shuffle(lines)
        return Case("structure", "shuffled lines", ("\n".join(lines) + "\n").encode())
    if choice == 15:
        return Case("structure", "single POI", valid_text(rng, 1).encode())
    if choice == 16:
        value = rng.choice(["[a]", "{x: 1}", "~", "''"])
        return Case("structure", "key of a collection", f"? {value}\n: 1\n{text}".encode())
    return Case("structure", "POI not a mapping",
                text.replace("  - {id: p0", "  - 3\n  - {id: p0", 1).replace(
                    "  - id: p0", "  - [p0]\n  - id: p0", 1).encode())


# ----------------------------------------------------------------------------- YAML features


def _laughs(rng: random.Random, levels: int, width: int) -> str:
    lines = ["l0: &l0 [" + ",".join(['"lol"'] * width) + "]"]
    for i in range(1, levels):
        lines.append(f"l{i}: &l{i} [" + ",".join([f"*l{i - 1}"] * width) + "]")
    return "\n".join(lines) + "\n"


def _yaml(rng: random.Random) -> Case:
    text = valid_text(rng)
    choice = rng.randrange(11)
    if choice == 0:
        out = text.replace("sampling: {rate_hz: 1.0}", "sampling: &s {rate_hz: 1.0}")
        out = out.replace("radius: 10.0", "radius: &r 10.0", 1)
        return Case("yaml", "harmless anchors", (out + "other: *s\n").encode())
    if choice == 1:
        levels, width = rng.randint(4, 12), rng.randint(3, 10)
        laughs = _laughs(rng, levels, width)
        where = rng.choice(["top", "pois", "position", "id"])
        if where == "top":
            out = laughs + text
        elif where == "pois":
            out = laughs + text[: text.index("pois:")] + f"pois: *l{levels - 1}\n"
        else:
            out = laughs + _replace_field(rng, text, where, f"*l{levels - 1}")
        return Case("yaml", f"alias bomb {width}^{levels} in {where}", out.encode())
    if choice == 2:
        out = rng.choice(["a: &a [*a]\n", "&a [1, *a]\n", "a: &a {b: *a}\n",
                          "pois: &p [*p, *p]\n"])
        return Case("yaml", "recursive alias", (out + text).encode() if out.startswith("a")
                    else out.encode())
    if choice == 3:
        return Case("yaml", "undefined alias", _replace_field(rng, text, "radius",
                                                              "*nowhere").encode())
    if choice == 4:
        field = rng.choice(NUMERIC_FIELDS)
        tag = rng.choice(["!!float abc", "!!int 1.5", "!!int 0x10", "!!float .inf", "!!str 5",
                          "!!binary aGVsbG8=", "!!timestamp 2001-12-14", "!!bool yes",
                          "!!null 3", "!foo 1", "!<tag:yaml.org,2002:float> '1.5'",
                          "!!python/object/apply:os.system ['true']", "!!float ''",
                          "!!int ''", "!!float 1e999", "!!int " + "9" * 5000, "! 1.0",
                          "!!float [1]", "!!map {a: 1}", "!!seq [1]", "!!set {a: ~}",
                          "!!omap [a: 1]", "!!pairs [a: 1]", "!!merge 1", "!!value 1",
                          "!!float 0x10", "!!int 1e3"])
        return Case("yaml", f"tag {tag[:20]}", _replace_field(rng, text, field, tag).encode())
    if choice == 5:
        out = "base: &b {radius: 10.0, process_noise: 0.5, measurement_noise: 40.0}\n" + text
        out = out.replace("  - {id: p0,", "  - {<<: *b, id: p0,", 1).replace(
            "  - id: p0", "  - <<: *b\n    id: p0", 1)
        return Case("yaml", "merge key", out.encode())
    if choice == 6:
        return Case("yaml", "complex key", ("? [a, b]\n: 1\n? {c: d}\n: 2\n" + text).encode())
    if choice == 7:
        directive = rng.choice(["%YAML 1.1\n---\n", "%YAML 1.2\n---\n", "%YAML 2.0\n---\n",
                                "%TAG ! tag:example.com,2000:\n---\n", "%FOO bar\n---\n",
                                "%YAML 1.1\n%YAML 1.1\n---\n"])
        return Case("yaml", "directive", (directive + text).encode())
    if choice == 8:
        field = rng.choice(NUMERIC_FIELDS)
        value = rng.choice(["|\n  1.0", ">\n  2.0", "'1.0'", '"1.0"', "\"1e-3\"", "|-\n  x"])
        out = text if "{id" in text else _replace_field(rng, text, field, value)
        return Case("yaml", "block or quoted scalar", out.encode())
    if choice == 9:
        anchors = "".join(f"a{i}: &a{i} {i}\n" for i in range(rng.randint(1000, 20000)))
        return Case("yaml", "many anchors", (anchors + text).encode())
    return Case("yaml", "anchor on a key", text.replace("sampling:", "&k sampling:", 1).encode())


# ----------------------------------------------------------------------------- numbers


NUMBER_FORMS = [
    "1e-3", "1E3", ".5", "-.5", "+1", "1.", "0x10", "0o10", "010", "1_000", "1e309", "-1e309",
    "1e-400", ".nan", ".inf", "-.inf", "'1.0'", "yes", "no", "true", "null", "~", "1.5.5", "1e",
    "e5", "--1", "0", "-0.0", "-1", "1/2", "12:30", "1,5", "١٢", "0b101", "NaN", "Infinity",
    "1.0e+3", "9" * 310, "9" * 400, "9" * 4301, "9" * 5000, "1" + "0" * 100_000,
    "0." + "1" * 100_000, "1e" + "9" * 50, "-" + "9" * 400,
]
#: Well-formed numbers of extreme magnitude: what they may mean is the planner's value ranges.
EXTREME_FORMS = ["1e30", "1e12", "1e-12", "1e300", "9223372036854775808", "1e-300", "2e-320",
                 "9" * 20, "1e-6", "1e6"]


def _numbers(rng: random.Random) -> Case:
    text = valid_text(rng)
    field = rng.choice((*NUMERIC_FIELDS, "position"))
    form = rng.choice(NUMBER_FORMS)
    if field == "position":
        value = "[" + ", ".join(rng.choice([form, "0.0", "10.0"]) for _ in range(3)) + "]"
    else:
        value = form
    label = f"{field} = {form[:12]}" + ("..." if len(form) > 12 else "")
    return Case("numbers", label, _replace_field(rng, text, field, value).encode())


def extreme_numbers(rng: random.Random) -> Case:
    """Values of sane form but extreme magnitude (the planner's value ranges; opt-in)."""
    text = valid_text(rng)
    field = rng.choice((*NUMERIC_FIELDS, "position"))
    form = rng.choice(EXTREME_FORMS)
    value = f"[{form}, 0.0, 20.0]" if field == "position" else form
    return Case("extreme", f"{field} = {form}", _replace_field(rng, text, field, value).encode())


# ----------------------------------------------------------------------------- sizes


def _sizes(rng: random.Random, limit: int) -> Case:
    text = valid_text(rng)
    choice = rng.randrange(7)
    if choice == 0:
        pad = "#" * 1000 + "\n"
        over = limit + rng.randint(1, 4096)
        body = text + pad * (over // len(pad) + 1)
        return Case("sizes", "just over the size bound", body.encode()[: over])
    if choice == 1:
        return Case("sizes", "sparse huge file", sparse_size=rng.choice([10**8, 10**10]))
    if choice == 2:
        return Case("sizes", "long id", _replace_field(rng, text, "id", "x" * rng.choice(
            [10**4, 10**6])).encode())
    if choice == 3:
        count = rng.choice([1000, 5000])
        poi = "  - {id: p, position: [0, 0, 20], radius: 10, process_noise: 1, " \
              "measurement_noise: 1}\n"
        head = text[: text.index("pois:")] + "pois:\n"
        return Case("sizes", f"{count} POIs on one spot", (head + poi * count).encode())
    if choice == 4:
        return Case("sizes", "long position", _replace_field(
            rng, text, "position", "[" + "1.0, " * rng.choice([10**4, 10**5]) + "1.0]").encode())
    if choice == 5:
        keys = ", ".join(f"k{i}: {i}" for i in range(rng.choice([10**3, 10**4])))
        return Case("sizes", "many keys", text.replace("vehicle: {", f"vehicle: {{{keys}, ",
                                                         1).encode())
    return Case("sizes", "long line", (text + "note: " + "word " * rng.choice([10**4, 10**5])
                                       + "\n").encode())


GENERATORS: dict[str, Callable[[random.Random], Case]] = {
    "encodings": _encodings, "structure": _structure, "yaml": _yaml, "numbers": _numbers,
}


def cases(seed: int, per_kind: int, size_limit: int, kinds: tuple[str, ...] = KINDS,
          extreme: int = 0) -> list[Case]:
    """``per_kind`` cases of each kind (``extreme`` extreme-value ones), reproducible by seed."""
    rng = random.Random(seed)
    out: list[Case] = []
    for kind in kinds:
        for _ in range(per_kind):
            out.append(_sizes(rng, size_limit) if kind == "sizes" else GENERATORS[kind](rng))
    out.extend(extreme_numbers(rng) for _ in range(extreme))
    return out


def valid_case(rng: random.Random) -> Case:
    """A valid file (the success path must stay one of the outcomes)."""
    return Case("valid", "valid", valid_text(rng).encode())


# ----------------------------------------------------------------------------- running


@dataclass(frozen=True)
class Outcome:
    """What one ``ftop`` run did.

    ``verdict``: ``clean`` (exit 2, one line naming the file), ``success``, ``traceback``,
    ``hang`` (killed at the timeout) or ``other`` (anything else).
    """

    verdict: str
    returncode: int | None
    stdout: str
    stderr: str
    seconds: float


def write_case(case: Case, path: os.PathLike[str] | str) -> None:
    """Write the file of ``case`` (a sparse file for ``sparse_size``)."""
    with open(path, "wb") as handle:
        if case.sparse_size:
            handle.truncate(case.sparse_size)
        else:
            handle.write(case.content)


def _limit_memory(limit_bytes: int) -> Callable[[], None]:
    def apply() -> None:
        import resource

        resource.setrlimit(resource.RLIMIT_AS, (limit_bytes, limit_bytes))

    return apply


def run_ftop(ftop: list[str], command: str, problem: str, out_dir: str, timeout: float,
             env: dict | None = None, memory_limit: int = 4 * 1024**3) -> Outcome:
    """Run ``ftop validate|plan`` on ``problem`` and classify what it did."""
    import subprocess
    import time

    args = [*ftop, command, problem]
    output = os.path.join(out_dir, "plan.json")
    if command == "plan":
        args += ["-o", output]
    started = time.monotonic()
    process = subprocess.Popen(args, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                               stdin=subprocess.DEVNULL, env=env, cwd=out_dir,
                               preexec_fn=_limit_memory(memory_limit))
    try:
        out, err = process.communicate(timeout=timeout)
    except subprocess.TimeoutExpired:
        process.kill()
        out, err = process.communicate()
        return Outcome("hang", None, out.decode(errors="replace"), err.decode(errors="replace"),
                       time.monotonic() - started)
    seconds = time.monotonic() - started
    stdout, stderr = out.decode(errors="replace"), err.decode(errors="replace")
    lines = stderr.splitlines()
    if "Traceback" in stderr:
        verdict = "traceback"
    elif process.returncode == 0:
        verdict = "success" if command == "validate" or os.path.exists(output) else "other"
    elif (process.returncode == 2 and not stdout and len(lines) == 1
          and lines[0].startswith(f"ftop {command}: error: {problem}")
          and not (command == "plan" and os.path.exists(output))):
        verdict = "clean"
    else:
        verdict = "other"
    if command == "plan" and os.path.exists(output):
        os.unlink(output)
    return Outcome(verdict, process.returncode, stdout, stderr, seconds)
