"""Poll the kernel's sockets in short slices: a missed wake-up then costs a slice, not a timeout.

The notebook client (``nbclient``, through ``jupyter_client``'s asyncio channels) waits for a
kernel message with one ``zmq.asyncio`` poll whose timeout is the whole remaining cell
timeout. That poll is woken by the socket's edge-triggered file descriptor; when the wake-up
is missed, the message sits in the socket until the timeout fires, and pyzmq's timeout path
then polls once more, finds it, and the cell "succeeds" after the full timeout with the
kernel idle all along. We measured this on this project: a control-chapter cell that runs in
0.3 s returned after exactly 600.0 s (the cell timeout then), no error raised; the
``execute_reply``'s own timestamp showed that the kernel had answered at once.

`poll_in_slices` replaces ``AsyncZMQSocketChannel.get_msg`` by the same wait cut into
``POLL_SLICE_S`` slices: every slice ends in pyzmq's synchronous re-poll, so a queued message
is found within one slice. It changes nothing else: the same messages, in the same order,
and ``queue.Empty`` after the same timeout.
"""

from __future__ import annotations

import time
from queue import Empty
from typing import Any

from jupyter_client.channels import AsyncZMQSocketChannel

POLL_SLICE_S = 0.5
_original_get_msg = AsyncZMQSocketChannel.get_msg


async def _get_msg_in_slices(
    self: AsyncZMQSocketChannel, timeout: float | None = None
) -> dict[str, Any]:
    """``get_msg`` with the wait cut into slices of at most ``POLL_SLICE_S`` seconds."""
    deadline = None if timeout is None else time.monotonic() + timeout
    while True:
        remaining = POLL_SLICE_S if deadline is None else deadline - time.monotonic()
        if remaining <= 0:
            raise Empty
        if await self.socket.poll(int(1000 * min(POLL_SLICE_S, remaining))):
            return await self._recv()


def poll_in_slices() -> None:
    """Install the sliced wait on every asyncio kernel channel of this process (idempotent)."""
    AsyncZMQSocketChannel.get_msg = _get_msg_in_slices  # type: ignore[method-assign]


def restore_polling() -> None:
    """Undo `poll_in_slices` (for comparison runs of the stress script)."""
    AsyncZMQSocketChannel.get_msg = _original_get_msg  # type: ignore[method-assign]
