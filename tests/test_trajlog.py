"""Tests of ``nwnlib.data.trajlog``: the authors' trajectory log and the dataset directory
(docs/design.md §5).

The samples under ``tests/data/authors/`` are unchanged excerpts of the authors' published logs
(provenance in ``tests/data/README.md``); the full files are the repository's vendored copies
(``data/authors/``).
The authors' own action regex is re-stated here as an independent oracle for what we write.
"""

from __future__ import annotations

import math
import os
import re
import types
from pathlib import Path

import pandas as pd
import pytest
from hypothesis import given
from hypothesis import strategies as st

from nwnlib import trajlog
from nwnlib.data import outputs
from nwnlib.data.outputs import OutputError
from nwnlib.data.trajlog import Action, Duration, TrajlogError

DATA = Path(__file__).resolve().parent / "data" / "authors"
SHARED = Path(__file__).resolve().parents[1] / "data" / "authors" / "ShoppingMall"   # vendored
SAMPLES = ["Dataset1_first300.txt", "Dataset1_noisy_first300.txt", "Testset4_noisy.txt"]
GOOD = "r4(5):p9(y4),p6(y3)"  # 19 characters; column k below is the k-th character (1-based)


def act(robot, duration, p_start, y_start, p_end, y_end) -> Action:
    return Action(robot, duration, p_start, p_end, frozenset(y_start), frozenset(y_end))


A1, A2 = act(4, 5.0, 9, {"y4"}, 6, {"y3"}), act(3, 6.0, 9, {"y4"}, 8, {"y8"})


def parse_all(text: str, tmp_path: Path) -> list:
    """Parse ``text`` with loads, read and iter_read; assert they agree and return the result."""
    f = tmp_path / "log.txt"
    f.write_bytes(text.encode("utf-8"))
    got = trajlog.read(f)
    assert list(trajlog.iter_read(f)) == got
    assert trajlog.loads(text) == got
    return got


# -- the authors' parser, as an oracle ---------------------------------------------------------
AUTHORS_RE = r"r(\d+)\((\d+(?:\.\d+)?)\):p(\d+)\(([^)]+)\),p(\d+)\(([^)]+)\)"


def oracle_parse(content: str) -> list[list[list[tuple]]]:
    out = []
    for block in content.strip().split("\n\n"):
        traj = []
        for line in block.split("\n"):
            step = []
            for action in line.split("-"):
                m = re.match(AUTHORS_RE, action.strip())
                assert m is not None and m.end() == len(action.strip()), action
                r, d, ps, ys, pe, ye = m.groups()
                step.append((int(r), float(d), int(ps), set(ys.split(",")), int(pe), set(ye.split(","))))
            traj.append(step)
        out.append(traj)
    return out


def as_oracle(trajectories) -> list[list[list[tuple]]]:
    return [[[(a.robot, float(a.duration), a.p_start, set(a.y_start), a.p_end, set(a.y_end))
              for a in step] for step in traj] for traj in trajectories]


# -- the authors' files ------------------------------------------------------------------------
def test_every_published_file_parses():
    import gzip

    files = sorted(SHARED.glob("*.txt.gz"))
    assert len(files) == 32
    for f in files:
        trajs = trajlog.read(f)
        assert len(trajs) == (2000 if f.name.startswith("Dataset") else 300), f.name
        assert list(trajlog.iter_read(f)) == trajs, f.name
        assert trajlog.dumps(trajs) == gzip.decompress(f.read_bytes()).decode("utf-8"), f.name


@pytest.mark.parametrize("name", SAMPLES)
def test_sample_parses_and_round_trips_byte_for_byte(name, tmp_path):
    text = (DATA / name).read_text(encoding="utf-8")
    trajs = trajlog.read(DATA / name)
    assert len(trajs) == 300
    assert list(trajlog.iter_read(DATA / name)) == trajs
    assert all(len(t) >= 1 and all(len(s) >= 1 for s in t) for t in trajs)
    assert {a.robot for t in trajs for s in t for a in s} == {1, 2, 3, 4}
    assert trajlog.dumps(trajs) == text
    out = tmp_path / "copy.txt"
    trajlog.write(trajs, out)
    assert out.read_bytes() == (DATA / name).read_bytes()
    assert trajlog.read(out) == trajs


@pytest.mark.parametrize("name", SAMPLES)
def test_what_we_write_reads_the_same_with_the_authors_parser(name, tmp_path):
    trajs = trajlog.read(DATA / name)
    out = tmp_path / "written.txt"
    trajlog.write(trajs, out)
    assert oracle_parse(out.read_text(encoding="utf-8")) == as_oracle(trajs)


def test_noisy_sample_keeps_two_decimal_durations():
    trajs = trajlog.read(DATA / "Dataset1_noisy_first300.txt")
    texts = {a.duration.text for t in trajs for s in t for a in s}
    assert all(re.fullmatch(r"\d+\.\d\d", x) for x in texts)
    assert any(x.endswith("0") for x in texts)  # e.g. "6.10": the trailing zero survives


# -- generated trajectories --------------------------------------------------------------------
labels_st = st.one_of(st.sampled_from([f"y{i}" for i in range(1, 13)]),
                      st.from_regex(r"[A-Za-z_][A-Za-z0-9_]{0,7}", fullmatch=True))
durations_st = st.one_of(st.integers(0, 10**6),
                         st.integers(0, 10**7).map(lambda n: n / 100),
                         st.floats(min_value=0, allow_nan=False, allow_infinity=False))
actions_st = st.builds(Action, robot=st.integers(0, 20), duration=durations_st,
                       p_start=st.integers(0, 30), p_end=st.integers(0, 30),
                       y_start=st.frozensets(labels_st, min_size=1, max_size=3),
                       y_end=st.frozensets(labels_st, min_size=1, max_size=3))
trajs_st = st.lists(st.lists(st.lists(actions_st, min_size=1, max_size=4).map(tuple),
                             min_size=1, max_size=5).map(tuple), max_size=4)


@given(trajs_st)
def test_generated_trajectories_round_trip(trajs):
    text = trajlog.dumps(trajs)
    back = trajlog.loads(text)
    assert back == trajs
    assert trajlog.dumps(back) == text
    if trajs:
        assert oracle_parse(text) == as_oracle(trajs)


@given(trajs_st)
def test_generated_trajectories_round_trip_through_files(tmp_path_factory, trajs):
    f = tmp_path_factory.mktemp("gen") / "log.txt"
    trajlog.write(trajs, f)
    assert trajlog.read(f) == trajs
    assert list(trajlog.iter_read(f)) == trajs


@given(durations_st)
def test_written_floats_come_back_equal(x):
    text = trajlog.format_duration(x)
    assert re.fullmatch(r"(0|[1-9][0-9]*)(\.[0-9]+)?", text)  # no exponent, no sign
    assert float(text) == x
    back = trajlog.parse_action(f"r1({text}):p1(y1),p2(y2)").duration
    assert isinstance(back, float) and back == x and str(back) == text


# -- format details ----------------------------------------------------------------------------
@pytest.mark.parametrize("text", [
    f"{GOOD}\r\n{GOOD}-r3(6):p9(y4),p8(y8)\r\n\r\n{GOOD}\r\n",  # CRLF
    f"{GOOD}\n{GOOD}-r3(6):p9(y4),p8(y8)\n\n\n\n{GOOD}\n\n\n",  # runs of blank lines
    f"{GOOD} \t\n{GOOD}-r3(6):p9(y4),p8(y8)\t\n \t\n{GOOD}  \n",  # trailing blanks; blank-ish line
    f"{GOOD}\n{GOOD}-r3(6):p9(y4),p8(y8)\n\n{GOOD}",  # no final newline
])
def test_layout_variants_are_accepted(text, tmp_path):
    assert parse_all(text, tmp_path) == [((A1,), (A1, A2)), ((A1,),)]


@pytest.mark.parametrize("text", ["", "\n", "\n\n \n\t\n", "\r\n\r\n"])
def test_empty_and_blank_files_hold_no_trajectories(text, tmp_path):
    assert parse_all(text, tmp_path) == []


def test_duration_text_is_kept_on_rewrite(tmp_path):
    text = "r4(5):p9(y4),p6(y3)-r3(4.20):p9(y4),p8(y8)\nr1(0.5):p6(y3),p5(y7)\n\n"
    (t,) = parse_all(text, tmp_path)
    d5, d420, d05 = t[0][0].duration, t[0][1].duration, t[1][0].duration
    assert all(isinstance(d, Duration) for d in (d5, d420, d05))
    assert (d5, d420, d05) == (5.0, 4.2, 0.5) and hash(d420) == hash(4.2)
    assert (str(d5), str(d420), trajlog.format_duration(d420)) == ("5", "4.20", "4.20")
    assert trajlog.dumps([t]) == text
    f = tmp_path / "again.txt"
    trajlog.write(trajlog.read(tmp_path / "log.txt"), f)
    assert f.read_text(encoding="utf-8") == text


def test_floats_are_written_as_shortest_decimals():
    got = [trajlog.format_duration(x) for x in (5, 5.0, 4.2, 0.1 + 0.2, 1e-7, 1e22)]
    assert got == ["5", "5", "4.2", "0.30000000000000004", "0.0000001", "10000000000000000000000"]


def test_label_sets_are_written_in_natural_order():
    a = act(1, 7, 3, {"y10", "y2", "y1"}, 4, {"z", "y12", "y9"})
    assert trajlog.format_action(a) == "r1(7):p3(y1,y2,y10),p4(y9,y12,z)"
    assert trajlog.parse_action("r1(7):p3(y10,y2),p4(y1)").y_start == {"y2", "y10"}


# -- malformed lines ---------------------------------------------------------------------------
BAD_LINES = [  # (line, 1-based column of the first offending character)
    ("x1(5):p9(y4),p6(y3)", 1),  # 'x' where 'r' belongs
    ("r4():p9(y4),p6(y3)", 4),  # "r4(" is 3 chars; the missing duration is at 4
    ("r4(five):p9(y4),p6(y3)", 4),  # the 'f' after "r4("
    ("r4(4.):p9(y4),p6(y3)", 6),  # "r4(4." is 5 chars; a digit is missing at 6
    ("r4(5)p9(y4),p6(y3)", 6),  # "r4(5)" is 5 chars; ':' missing at 6
    ("r4(5):9(y4),p6(y3)", 7),  # "r4(5):" is 6 chars; 'p' missing at 7
    ("r4(5):p9(),p6(y3)", 10),  # "r4(5):p9(" is 9 chars; a label is missing at 10
    ("r4(5):p9(y4,y4),p6(y3)", 13),  # "r4(5):p9(y4," is 12 chars; the second y4 starts at 13
    (GOOD + "-", 21),  # 19 chars + '-' at 20; the empty action at 21
    (GOOD + "--r3(6):p9(y4),p8(y8)", 21),  # the empty action between the dashes, at 21
    (GOOD + " p1(y5)", 20),  # the space right after the 19-char action
    (" " + GOOD, 1),  # leading space
    ("r4(5):p9(y4),p6(y3", 19),  # 18 chars; the closing ')' is missing at 19
    ("r4(5):p09(y4),p6(y3)", 8),  # "r4(5):p" is 7 chars; the leading zero at 8
    ("r04(5):p9(y4),p6(y3)", 2),  # "r" then the leading zero at 2
]


@pytest.mark.parametrize(("bad", "column"), BAD_LINES)
def test_malformed_line_is_located(bad, column, tmp_path):
    text = f"{GOOD}\n{bad}\n\n{GOOD}\n"
    f = tmp_path / "log.txt"
    f.write_text(text, encoding="utf-8")
    for where, call in ((str(f), lambda: trajlog.read(f)), (str(f), lambda: list(trajlog.iter_read(f))),
                        ("<string>", lambda: trajlog.loads(text))):
        with pytest.raises(TrajlogError) as info:
            call()
        err = info.value
        assert isinstance(err, ValueError)
        assert (err.path, err.line, err.column) == (where, 2, column)
        assert bad in str(err) and str(err).startswith(f"{where}:2:{column}: ")


def test_error_line_counts_blank_lines(tmp_path):
    # 2nd trajectory, 3rd line = file line 6 (lines 1-2, blank 3, lines 4-6); the bad action is the
    # second of the line: GOOD is 19 chars, '-' is 20, "r3(" is 21-23, so the 's' of "six" is 24.
    text = f"{GOOD}\n{GOOD}\n\n{GOOD}\n{GOOD}\n{GOOD}-r3(six):p9(y4),p8(y8)\n\n"
    f = tmp_path / "log.txt"
    f.write_text(text.replace("\n", "\r\n"), encoding="utf-8")
    for call in (lambda: trajlog.read(f), lambda: list(trajlog.iter_read(f))):
        with pytest.raises(TrajlogError) as info:
            call()
        assert (info.value.path, info.value.line, info.value.column) == (str(f), 6, 24)
        assert "r3(six):p9(y4),p8(y8)" in str(info.value)


def test_non_ascii_digit_in_duration_is_located():
    # "r4(" is 3 chars: the Arabic-Indic digit five at 4 is what the grammar rejects.
    with pytest.raises(TrajlogError) as info:
        trajlog.parse_action("r4(\u0665):p9(y4),p6(y3)")
    assert info.value.column == 4 and "duration" in info.value.message


def _non_utf8_file(tmp_path: Path) -> Path:
    f = tmp_path / "latin1.txt"
    f.write_bytes(f"{GOOD}\n\n".encode() + b"r4(5):p9(y\xff4),p6(y3)\n")  # 0xff: line 3, column 11
    return f


def test_non_utf8_file_is_an_error_naming_it(tmp_path):
    f = _non_utf8_file(tmp_path)
    for call in (lambda: trajlog.read(f), lambda: list(trajlog.iter_read(f))):
        with pytest.raises(TrajlogError) as info:
            call()
        assert isinstance(info.value, ValueError) and info.value.path == str(f)
        assert "UTF-8" in str(info.value) and "0xff" in str(info.value)


def test_non_utf8_file_error_names_line_and_column(tmp_path):
    f = _non_utf8_file(tmp_path)  # docs/design.md §5: the error names the file, line and column
    with pytest.raises(TrajlogError) as info:
        trajlog.read(f)
    assert (info.value.line, info.value.column) == (3, 11)


def test_iter_read_streams(tmp_path):
    f = tmp_path / "log.txt"
    f.write_text(f"{GOOD}\n\n{GOOD}\n{GOOD}\nr4(5):p9(y4)\n\n", encoding="utf-8")
    it = trajlog.iter_read(f)
    assert isinstance(it, types.GeneratorType)
    assert next(it) == ((A1,),)  # yielded before the bad line 5 is reached
    with pytest.raises(TrajlogError) as info:
        next(it)
    assert (info.value.line, info.value.column) == (5, 13)  # "r4(5):p9(y4)" is 12 chars
    with pytest.raises(TrajlogError):
        trajlog.read(f)


# -- writer errors -----------------------------------------------------------------------------
@pytest.mark.parametrize(("trajs", "match"), [
    ([((A1,),), ()], "trajectory 1 has no steps"),
    ([((A1,), ())], "trajectory 0 step 1 has no actions"),
    ([((A1._replace(duration=-1.0),),)], "duration must be finite and >= 0"),
    ([((A1._replace(duration=math.nan),),)], "duration must be finite and >= 0"),
    ([((A1._replace(duration=math.inf),),)], "duration must be finite and >= 0"),
    ([((A1._replace(duration="5"),),)], "duration must be a number"),
    ([((A1._replace(y_end=frozenset()),),)], "at least one label"),
    ([((A1._replace(y_start=frozenset({"y-1"})),),)], "not a proposition name"),
    ([((A1._replace(robot=True),),)], "robot must be an integer"),
    ([((A1._replace(p_end=-2),),)], "p_end must be an integer"),
])
def test_writer_rejects_what_the_log_cannot_hold(trajs, match, tmp_path):
    with pytest.raises(ValueError, match=match):
        trajlog.dumps(trajs)
    with pytest.raises(ValueError, match=match):
        trajlog.write(trajs, tmp_path / "log.txt")
    assert os.listdir(tmp_path) == []  # nothing written, no temp file left


# -- tables ------------------------------------------------------------------------------------
def test_to_frame():
    b = act(2, Duration("4.20"), 6, {"y3"}, 5, {"y7", "y10", "y2"})
    frame = trajlog.to_frame([((A1, A2), (b,)), ((A2,),)])
    assert list(frame.columns) == ["trajectory", "step", "action", "robot", "duration", "p_start",
                                   "p_end", "y_start", "y_end"]
    assert len(frame) == 4
    assert frame.values.tolist() == [
        [0, 0, 0, 4, 5.0, 9, 6, "y4", "y3"],
        [0, 0, 1, 3, 6.0, 9, 8, "y4", "y8"],
        [0, 1, 0, 2, 4.2, 6, 5, "y3", "y2,y7,y10"],
        [1, 0, 0, 3, 6.0, 9, 8, "y4", "y8"],
    ]
    assert type(frame.loc[2, "duration"]) is not Duration
    assert len(trajlog.to_frame(trajlog.read(DATA / SAMPLES[0]))) == sum(
        len(s) for t in trajlog.read(DATA / SAMPLES[0]) for s in t)


# -- dataset directories -----------------------------------------------------------------------
TRAJS = [((A1,), (A1, A2)), ((A2,),)]
LABELS = [{"index": 0, "label": 0, "case": "normal", "variant": "a", "relabelled": False, "seed": 7},
          {"index": 1, "label": 1, "case": "spurious", "variant": "b", "relabelled": True, "seed": 8}]
META = {"environment": "ShoppingMall", "counts": {"deadlocks": 0}, "version": "0.1.0"}


def snapshot(directory: Path) -> dict[str, bytes]:
    return {p.name: p.read_bytes() for p in sorted(directory.iterdir())}


@pytest.mark.parametrize("as_frame", [False, True])
def test_dataset_round_trip(as_frame, tmp_path):
    d = tmp_path / "ds"
    labels = pd.DataFrame(LABELS) if as_frame else LABELS
    assert trajlog.write_dataset(d, TRAJS, labels, META) == d
    assert sorted(os.listdir(tmp_path)) == ["ds"]
    assert sorted(os.listdir(d)) == ["labels.csv", "meta.json", "trajectories.txt"]
    ds = trajlog.read_dataset(d)
    assert ds.trajectories == TRAJS and ds.meta == META and ds.path == str(d) and ds.y == [0, 1]
    assert ds.labels.to_dict("records") == LABELS
    pd.testing.assert_frame_equal(ds.labels, pd.DataFrame(LABELS))
    assert (d / "labels.csv").read_text().splitlines()[0] == "index,label,case,variant,relabelled,seed"


def test_dataset_labels_are_sorted_by_index(tmp_path):
    trajlog.write_dataset(tmp_path / "ds", TRAJS, LABELS[::-1], META)
    assert trajlog.read_dataset(tmp_path / "ds").labels["case"].tolist() == ["normal", "spurious"]


def test_rewriting_a_dataset_replaces_it_wholly_on_request(tmp_path):
    d = tmp_path / "ds"
    trajlog.write_dataset(d, TRAJS, LABELS, META)
    before = snapshot(d)
    with pytest.raises(OutputError, match="a previous dataset directory.*replace=True replaces"):
        trajlog.write_dataset(d, TRAJS[:1], LABELS[:1], {"n": 1})
    assert snapshot(d) == before
    trajlog.write_dataset(d, TRAJS[:1], LABELS[:1], {"n": 1}, replace=True)
    assert sorted(os.listdir(d)) == ["labels.csv", "meta.json", "trajectories.txt"]
    assert sorted(os.listdir(tmp_path)) == ["ds"]
    ds = trajlog.read_dataset(d)
    assert (ds.trajectories, ds.y, ds.meta) == (TRAJS[:1], [0], {"n": 1})


@pytest.mark.parametrize("foreign", ["stale.txt", "sub/notes.txt"])
def test_a_dataset_folder_holding_anything_else_is_never_replaced(foreign, tmp_path):
    d = tmp_path / "ds"
    trajlog.write_dataset(d, TRAJS, LABELS, META)
    (d / foreign).parent.mkdir(exist_ok=True)
    (d / foreign).write_text("the user's")
    tree = {str(f.relative_to(d)): f.read_bytes() for f in d.rglob("*") if f.is_file()}
    with pytest.raises(OutputError, match="not a dataset directory written by nwn"):
        trajlog.write_dataset(d, TRAJS[:1], LABELS[:1], {"n": 1}, replace=True)
    assert {str(f.relative_to(d)): f.read_bytes() for f in d.rglob("*") if f.is_file()} == tree
    assert sorted(os.listdir(tmp_path)) == ["ds"]


BAD_LABELS = [  # (labels for TRAJS, CSV line or None, message)
    ([{"index": 0}, {"index": 1}], None, "missing required column 'label'"),
    ([{"index": 0, "label": 0}], None, "missing indices [1]"),
    ([{"index": 0, "label": 0}, {"index": 0, "label": 1}], 3, "duplicate index 0 (first at line 2)"),
    ([{"index": 0, "label": 0}, {"index": 1, "label": 2}], 3, "label 2 is not 0"),
    ([{"index": 0, "label": 0}, {"index": 2, "label": 0}], 3, "index 2 is not a trajectory"),
    ([{"index": 0.5, "label": 0}, {"index": 1, "label": 0}], 2, "index 0.5 is not a trajectory"),
]


@pytest.mark.parametrize(("labels", "line", "message"), BAD_LABELS)
def test_bad_labels_fail_write_and_leave_the_directory_untouched(labels, line, message, tmp_path):
    d = tmp_path / "ds"
    trajlog.write_dataset(d, TRAJS, LABELS, META)
    before = snapshot(d)
    with pytest.raises(TrajlogError) as info:
        trajlog.write_dataset(d, TRAJS, labels, {"other": True}, replace=True)
    assert (info.value.path, info.value.line) == ("labels", line)
    assert message in info.value.message
    assert snapshot(d) == before and sorted(os.listdir(tmp_path)) == ["ds"]


@pytest.mark.parametrize(("csv_text", "line", "message"), [
    ("index,case\n0,a\n1,b\n", None, "missing required column 'label'"),
    ("index,label\n0,0\n", None, "missing indices [1]"),
    ("index,label\n0,0\n0,1\n", 3, "duplicate index 0"),
    ("index,label\n0,0\n1,2\n", 3, "label 2 is not 0"),
    ("index,label\n0,0\nx1,1\n", 3, "index 'x1' is not an integer"),
    ("index,label\n0,0\n1.0,1\n", 3, "index '1.0' is not an integer"),
    ("index,label\n0,0\n1,yes\n", 3, "label 'yes' is not an integer"),
    ("index,label\n0,0\n5,1\n", 3, "index 5 is not a trajectory"),
    ("index,label\n0,0\n\n1,2\n", 4, "label 2 is not 0"),  # the blank line 3 is a CSV line too
])
def test_bad_labels_csv_is_located(csv_text, line, message, tmp_path):
    d = tmp_path / "ds"
    trajlog.write_dataset(d, TRAJS, LABELS, META)
    (d / "labels.csv").write_text(csv_text)
    with pytest.raises(TrajlogError) as info:
        trajlog.read_dataset(d)
    assert (info.value.path, info.value.line) == (str(d / "labels.csv"), line)
    assert message in info.value.message and str(d / "labels.csv") in str(info.value)


def test_failure_while_writing_files_leaves_no_trace(tmp_path):
    d = tmp_path / "ds"
    trajlog.write_dataset(d, TRAJS, LABELS, META)
    before = snapshot(d)
    unencodable = [dict(LABELS[0], case="\ud800"), LABELS[1]]  # a lone surrogate: not UTF-8
    with pytest.raises(UnicodeEncodeError):
        trajlog.write_dataset(d, TRAJS, unencodable, META, replace=True)
    assert snapshot(d) == before and sorted(os.listdir(tmp_path)) == ["ds"]


@pytest.mark.parametrize("exchange", [True, False])
def test_failure_when_swapping_in_the_new_directory_keeps_the_old_one(exchange, tmp_path,
                                                                     monkeypatch):
    d = tmp_path / "ds"
    trajlog.write_dataset(d, TRAJS, LABELS, META)
    before = snapshot(d)
    real_replace = os.replace

    def replace(src, dst):  # the rename of the finished temp folder onto the target fails
        if str(src).endswith(".tmp"):
            raise OSError("simulated rename failure")
        real_replace(src, dst)

    def exchange_fails(a, b):
        raise OSError("simulated exchange failure")

    monkeypatch.setattr(os, "replace", replace)
    monkeypatch.setattr(outputs, "_exchange", exchange_fails if exchange else lambda a, b: False)
    with pytest.raises(OSError, match="simulated"):
        trajlog.write_dataset(d, TRAJS[:1], LABELS[:1], META, replace=True)
    monkeypatch.undo()
    assert sorted(os.listdir(tmp_path)) == ["ds"]
    assert snapshot(d) == before


@pytest.mark.parametrize("exchange", [True, False])
def test_replacing_a_dataset_leaves_nothing_aside(exchange, tmp_path, monkeypatch):
    d = tmp_path / "ds"
    trajlog.write_dataset(d, TRAJS, LABELS, META)
    if not exchange:
        monkeypatch.setattr(outputs, "_exchange", lambda a, b: False)
    trajlog.write_dataset(d, TRAJS[:1], LABELS[:1], {"n": 1}, replace=True)
    assert sorted(os.listdir(tmp_path)) == ["ds"]
    assert trajlog.read_dataset(d).meta == {"n": 1}


def test_meta_must_be_a_json_object(tmp_path):
    d = tmp_path / "ds"
    trajlog.write_dataset(d, TRAJS, LABELS, META)
    (d / "meta.json").write_text("[1, 2]\n")
    with pytest.raises(TrajlogError, match="expected a JSON object") as info:
        trajlog.read_dataset(d)
    assert info.value.path == str(d / "meta.json")
    (d / "meta.json").write_text('{\n  "a": 1,\n}\n')
    with pytest.raises(TrajlogError, match="invalid JSON") as info:
        trajlog.read_dataset(d)
    assert (info.value.path, info.value.line) == (str(d / "meta.json"), 3)


@pytest.mark.parametrize("name", ["trajectories.txt", "labels.csv", "meta.json"])
def test_missing_file_is_named(name, tmp_path):
    d = tmp_path / "ds"
    trajlog.write_dataset(d, TRAJS, LABELS, META)
    (d / name).unlink()
    with pytest.raises(TrajlogError, match="missing file") as info:
        trajlog.read_dataset(d)
    assert info.value.path == str(d / name) and str(d / name) in str(info.value)


def test_dataset_log_errors_name_the_log(tmp_path):
    d = tmp_path / "ds"
    trajlog.write_dataset(d, TRAJS, LABELS, META)
    (d / "trajectories.txt").write_text(f"{GOOD}\nr4(5):p9(y4),p6()\n\n")
    with pytest.raises(TrajlogError) as info:
        trajlog.read_dataset(d)
    # "r4(5):p9(y4),p6(" is 16 chars: the missing label is at column 17 of line 2
    assert (info.value.path, info.value.line, info.value.column) == (str(d / "trajectories.txt"), 2, 17)
