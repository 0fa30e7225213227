"""A signal whose handler runs inside a finalizer or a weakref callback is not lost.

Found by ``benchmarks/bench_faults.py`` (1 of 500 trials): SIGTERM 14 s into ``run-all --only fig9`` arrived while
matplotlib's transform tree ran a weakref callback; Python reported the handler's ``Interrupted`` as "Exception
ignored" (a traceback on stderr) and the run finished with exit 0 as if no signal had come. The signal is now held
like one inside a critical section and raised when the next one ends (at the latest, the output's commit).
"""

import signal
import weakref

import pytest

from diffbot_mj import errors
from diffbot_mj.outdir import signals_raise


class _Thing:
    pass


def _signal_inside_a_weakref_callback(sig: int) -> None:
    thing = _Thing()
    weakref.finalize(thing, signal.raise_signal, sig)    # the handler runs inside finalize's Python code
    del thing


@pytest.mark.parametrize("sig", [signal.SIGTERM, signal.SIGINT])
def test_held_then_raised_at_the_next_critical_section_end(capsys, sig):
    with signals_raise():
        _signal_inside_a_weakref_callback(sig)
        assert errors.signal_pending()                   # swallowed by Python, held by us
        errors.critical_enter()
        with pytest.raises(errors.Interrupted) as e:
            errors.critical_leave()
    assert e.value.exit_code == 128 + sig
    assert not errors.signal_pending()
    assert "Exception ignored" not in capsys.readouterr().err


def test_held_then_raised_when_the_command_ends_without_another_critical_section():
    with pytest.raises(errors.Interrupted) as e:
        with signals_raise():
            _signal_inside_a_weakref_callback(signal.SIGTERM)
    assert e.value.exit_code == 143 and not errors.signal_pending()


def test_other_unraisable_exceptions_still_reach_the_previous_hook(monkeypatch):
    seen = []
    monkeypatch.setattr("sys.unraisablehook", lambda args: seen.append(type(args.exc_value)))
    with signals_raise():
        thing = _Thing()
        weakref.finalize(thing, lambda: 1 / 0)
        del thing
    assert seen == [ZeroDivisionError] and not errors.signal_pending()
