"""pin_dem.memo: a bounded memo keeps what it computed and empties itself past its bound."""

from __future__ import annotations

from pin_dem.memo import recall, remember


def test_recall_computes_once_per_key_and_the_memo_stays_bounded() -> None:
    memo: dict[object, object] = {}
    calls: list[int] = []

    def make(k: int):
        calls.append(k)
        return [k]

    first = recall(memo, 1, lambda: make(1), limit=3)
    assert recall(memo, 1, lambda: make(1), limit=3) is first and calls == [1]
    for k in range(2, 10):
        recall(memo, k, lambda k=k: make(k), limit=3)
        assert len(memo) <= 4  # emptied when it holds more than the bound
    assert calls == list(range(1, 10))
    assert remember(memo, "x", 5, limit=3) == 5 and memo["x"] == 5
