"""What the drivers raise when hardware is not there or answers nonsense, and gpiozero's start-up
wrapped to say why."""
from __future__ import annotations

import warnings
from typing import Callable, TypeVar

T = TypeVar('T')


class HardwareUnavailable(RuntimeError):
    """A device or bus is absent or is not what the configuration says; the message is one line."""


class ImuReadError(OSError):
    """A chip answered but its data were unusable (it was found reset and has been restarted)."""


def build_gpio(build: Callable[[], T], what: str) -> T:
    """Run ``build`` (which creates gpiozero devices) and return its result.

    gpiozero reports each pin library it could not load as a warning before failing; these are
    gathered into the one-line HardwareUnavailable message instead of being printed.
    """
    from gpiozero import GPIOZeroError
    from gpiozero.exc import PinFactoryFallback
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter('always', PinFactoryFallback)
        try:
            return build()
        except (GPIOZeroError, OSError) as exc:
            reasons = '; '.join(str(w.message) for w in caught if issubclass(w.category, PinFactoryFallback))
            detail = f' ({reasons})' if reasons else ''
            raise HardwareUnavailable(f'cannot use the GPIO pins for {what}: {exc}{detail}') from None
