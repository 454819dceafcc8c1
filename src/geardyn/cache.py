"""A least-recently-used lookup on an :class:`~collections.OrderedDict`: the families'
systems and problems and the shooting problems' propagators keep their last few this way
(a corrector revisits its points)."""

from __future__ import annotations

from collections import OrderedDict
from collections.abc import Callable, Hashable
from typing import Any


def lru_get(cache: OrderedDict, key: Hashable, make: Callable[[], Any], size: int) -> Any:
    """``cache[key]``, made by ``make()`` on a miss; the least recently used entry is dropped
    once there are more than ``size``."""
    value = cache.get(key)
    if value is None:
        value = cache[key] = make()
        if len(cache) > size:
            cache.popitem(last=False)
    else:
        cache.move_to_end(key)
    return value
