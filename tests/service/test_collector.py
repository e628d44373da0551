"""A body is parsed, and a single request's work done, with Python's cyclic collector paused: its
walks over a large body's many objects were most of the parse's time, and the deadline could not
stop them (issue 42, M1).  What a paused work raises does not keep the body alive past it."""

from __future__ import annotations

import gc
import threading
import traceback
import weakref

import pytest

from service.problems import problem
from service.web.body import collector_paused, parse_json, paused


@pytest.fixture(autouse=True)
def _collector_on():
    was = gc.isenabled()
    gc.enable()
    yield
    if not was:
        gc.disable()


def test_the_collector_is_paused_until_the_last_work_under_way_ends():
    first_in, second_in, first_out = threading.Event(), threading.Event(), threading.Event()
    seen = {}

    def first():
        with collector_paused():
            first_in.set()
            assert second_in.wait(60)
            seen["first"] = gc.isenabled()
        first_out.set()

    def second():
        assert first_in.wait(60)
        with collector_paused():
            second_in.set()
            assert first_out.wait(60)
            seen["second, the first over"] = gc.isenabled()

    threads = [threading.Thread(target=first), threading.Thread(target=second)]
    for t in threads:
        t.start()
    for t in threads:
        t.join(60)
    assert seen == {"first": False, "second, the first over": False}
    assert gc.isenabled()


def test_a_collector_paused_already_is_left_paused():
    gc.disable()
    with collector_paused():
        assert not gc.isenabled()
    assert not gc.isenabled()


def test_a_parse_pauses_the_collector_and_gives_it_back():
    from service.web import body

    calls = []

    def count(phase, info):
        if phase == "start":
            calls.append(body._pausing[0])  # how many paused works were under way

    gc.callbacks.append(count)
    try:
        doc = parse_json(
            b'{"features": [' + b",".join(b'{"c": [[1, 2], [3, 4]]}' for _ in range(50_000)) + b"]}"
        )
    finally:
        gc.callbacks.remove(count)
    assert len(doc["features"]) == 50_000
    assert not any(calls), "a collection ran during the parse"  # 100 000 containers made
    assert gc.isenabled()


class _Body:
    """Stands for a parsed body: something a work's frames hold."""


def test_what_a_paused_work_raises_does_not_keep_its_frames_locals():
    ref = []

    def work():
        body = _Body()
        ref.append(weakref.ref(body))
        raise problem("Malformed JSON", "the body is not valid JSON")

    with pytest.raises(Exception) as e:
        paused(work)
    assert ref[0]() is None, "the body outlived the work in its traceback"
    assert e.value.status == 400
    assert "work" in [f.name for f in traceback.extract_tb(e.value.__traceback__)]
    assert gc.isenabled()


def test_a_paused_works_answer_comes_back():
    assert paused(lambda a, b: (a, b, gc.isenabled()), 1, 2) == (1, 2, False)
    assert gc.isenabled()
