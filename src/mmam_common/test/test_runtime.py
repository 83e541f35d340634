"""settle_garbage_collector: start-up's objects leave the collector's generations."""

import gc

from mmam_common.ros.runtime import settle_garbage_collector


def test_objects_alive_at_the_call_are_frozen_and_new_ones_are_not():
    try:
        kept = [[i] for i in range(1000)]
        settle_garbage_collector()
        frozen = gc.get_freeze_count()
        assert frozen >= len(kept)
        cycle: list = []
        cycle.append(cycle)
        del cycle
        assert gc.collect() >= 1  # a cycle made after the call is still collected
        assert gc.get_freeze_count() == frozen
    finally:
        gc.unfreeze()
