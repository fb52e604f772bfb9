"""ApproximateStampSync fed directly (no graph), as message_filters' test_approxsync does."""
import pytest

from cyclist_state_ros.core.stamp_sync import ApproximateStampSync

MS = 1_000_000


def test_exact_stamps_pair_in_either_arrival_order():
    got = []
    sync = ApproximateStampSync(queue_size=5, slop_ns=0, callback=lambda a, b: got.append((a, b)))
    assert sync.add(0, 100 * MS, 'img100') == []
    assert sync.add(1, 100 * MS, 'det100') == [('img100', 'det100')]
    assert sync.add(1, 200 * MS, 'det200') == []
    assert sync.add(0, 200 * MS, 'img200') == [('img200', 'det200')]
    assert got == [('img100', 'det100'), ('img200', 'det200')]
    assert sync.pending(0) == sync.pending(1) == 0
    assert sync.counters.matched_pairs == 2


def test_slop_decides_and_the_closest_partner_wins():
    sync = ApproximateStampSync(queue_size=10, slop_ns=10 * MS)
    sync.add(0, 100 * MS, 'a')
    sync.add(0, 108 * MS, 'b')
    # 105 is 5 ms from 100 and 3 ms from 108: b is closer.
    assert sync.add(1, 105 * MS, 'x') == [('b', 'x')]
    # 'a' is older than the matched pair: stale, dropped and counted.
    assert sync.pending(0) == 0 and sync.counters.stale[0] == 1
    sync.add(0, 200 * MS, 'c')
    assert sync.add(1, 211 * MS, 'y') == []          # 11 ms > slop
    assert sync.pending(0) == 1 and sync.pending(1) == 1


def test_queue_size_evicts_oldest_and_stale_items_go():
    sync = ApproximateStampSync(queue_size=3, slop_ns=0)
    for k in range(5):
        sync.add(0, k * MS, f'img{k}')
    assert sync.pending(0) == 3 and sync.counters.evicted[0] == 2
    assert sync.add(1, 0, 'det0') == []              # its image was evicted
    assert sync.add(1, 4 * MS, 'det4') == [('img4', 'det4')]
    # det0 and images 2, 3 were older than the pair: gone.
    assert sync.pending(0) == 0 and sync.pending(1) == 0
    assert sync.counters.stale == [2, 1]


def test_late_item_keeps_queue_ordered():
    sync = ApproximateStampSync(queue_size=10, slop_ns=0)
    sync.add(0, 30 * MS, 'img30')
    sync.add(0, 10 * MS, 'img10')                    # arrives late
    assert sync.add(1, 10 * MS, 'det10') == [('img10', 'det10')]
    assert sync.pending(0) == 1                      # img30 is newer: still waiting
    assert sync.add(1, 30 * MS, 'det30') == [('img30', 'det30')]


@pytest.mark.parametrize('kwargs', [{'queue_size': 0}, {'slop_ns': -1}])
def test_bad_settings_are_refused(kwargs):
    with pytest.raises(ValueError):
        ApproximateStampSync(**kwargs)


def test_bad_stream_is_refused():
    with pytest.raises(ValueError, match='stream'):
        ApproximateStampSync().add(2, 0, 'x')
