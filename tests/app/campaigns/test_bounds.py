"""The bounds on a campaign's text, checked before a parser sees it (`app.campaigns.bounds`)."""

from pathlib import Path

import pytest

from app.campaigns.bounds import MAX_DEPTH, MAX_TEXT_CHARS, check_bounds
from app.campaigns.spec import load_campaign

CAMPAIGNS = Path(__file__).parents[3] / "presets" / "campaigns"


@pytest.mark.parametrize(
    "path", sorted(p for p in CAMPAIGNS.glob("*.toml") if "[[steps]]" in p.read_text()),
    ids=lambda p: p.name,
)  # fmt: skip
def test_every_shipped_campaign_is_within_the_bounds(path):
    check_bounds(path.read_text(), "toml")
    load_campaign(path)


def test_a_dotted_key_of_sixteen_parts_passes_and_seventeen_does_not():
    check_bounds(".".join("k" * 16) + " = 1", "toml")
    with pytest.raises(ValueError, match="a dotted key of 17 parts; at most 16"):
        check_bounds(" . ".join("k" * 17) + " = 1", "toml")
    with pytest.raises(ValueError, match="17 parts"):
        check_bounds("[" + ".".join('"k"' * 17) + "]", "toml")  # quoted parts count


@pytest.mark.parametrize(
    "text",
    [
        'name = "v1.2.3.4.5.6.7.8.9.10.11.12.13.14.15.16.17.18"',  # a string
        "name = 'a.b.c.d.e.f.g.h.i.j.k.l.m.n.o.p.q.r.s'",
        'name = """a.b.c.d.e.f.g.h.\ni.j.k.l.m.n.o.p.q.r.s"""',  # over lines
        "repeats = 2 # a.b.c.d.e.f.g.h.i.j.k.l.m.n.o.p.q.r.s [[[[[[[[[[[[[[[[[[",
        'name = "[[[[[[[[[[[[[[[[[[[[[[[[["',
        "values = [0.1, 0.2, 0.3, 0.4, 0.5, 0.6, 0.7, 0.8, 0.9, 1.0, 1.1, 1.2, 1.3, 1.4, 1.5]",
    ],
)
def test_dots_and_brackets_in_strings_comments_and_numbers_do_not_count(text):
    check_bounds(text, "toml")


def test_brackets_nest_at_most_sixteen_deep_in_either_format():
    nested = "[" * MAX_DEPTH + "]" * MAX_DEPTH
    check_bounds(f'{{"a": {nested[1:-1]}}}', "json")
    check_bounds(f"a = {nested}", "toml")
    with pytest.raises(ValueError, match="nests 17 brackets deep"):
        check_bounds("[" + nested + "]", "json")
    with pytest.raises(ValueError, match="nests 17 brackets deep"):
        check_bounds('{"a": "]]]]", "b": ' + "{" * 16 + "}" * 16 + "}", "json")


def test_the_size_is_bounded():
    with pytest.raises(ValueError, match=f"at most {MAX_TEXT_CHARS}"):
        check_bounds(" " * (MAX_TEXT_CHARS + 1), "json")


@pytest.mark.parametrize(
    "text",
    ["s" * 999_999, "'" * 999_999, '"' * 999_999, '"""x\n' * 199_999, '"\\"' * 333_333,
     "a." * 499_999, "[]" * 499_999, "#" * 999_999, '"' + "\\" * 999_998],
    ids=["a word", "apostrophes", "quotes", "open strings", "escapes", "dots", "brackets",
         "hashes", "backslashes"],
)  # fmt: skip
def test_a_megabyte_of_anything_is_scanned_in_one_pass(text):
    """A backtracking scan took minutes on the first of these; a linear one, a fraction of a
    second (no time is asserted: a quadratic scan would hang the suite)."""
    refused = 0
    for kind in ("toml", "json"):
        try:
            check_bounds(text, kind)
        except ValueError:
            refused += 1
    assert refused <= 1  # only the TOML of dots (a key of 500 000 parts)
