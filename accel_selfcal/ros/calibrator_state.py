"""The calibrator's state on disk: lock it, restore the pipeline from it, save it (counted).

No Node: :class:`CalibratorState` takes the node's name, its ``state_file`` parameter and
a logger; :func:`restored_pipeline` and :func:`state_payload` are plain functions of the
pipeline's settings and state. The file format, its atomic writes and the lock are
accel_selfcal/state_store.py's.
"""
import dataclasses
import time

from accel_selfcal.core.calibration import check_plausible
from accel_selfcal.core.errors import StateError
from accel_selfcal.core.pipeline import StreamingPipeline
from accel_selfcal.ros.calibrator_params import TUNABLE
from accel_selfcal.state_store import adopt_legacy, default_state_path, StateStore

#: Pipeline settings the saved accumulators depend on: a state saved under other values
#: is incompatible.
STRUCTURAL = ('statistic', 'integer_input', 'input_min', 'input_max', 'horizon_windows',
              'prescale')


def state_payload(fq_name, config, prior, prior_source, pipeline):
    """Return what a save writes: the node's name, settings, prior and pipeline state."""
    return {'node': fq_name, 'config': dataclasses.asdict(config),
            'prior': prior.to_dict(), 'prior_source': prior_source,
            'pipeline': pipeline.get_state()}


def restored_pipeline(payload, config, prior, sanity_ref):
    """Return a StreamingPipeline with a saved payload's state under today's settings.

    The structural settings (:data:`STRUCTURAL`) must be those it was saved with; the
    warm-up, the detector's floor and the prior's spread are today's (a publishing
    policy and the prior, not part of the accumulators); the tunables given now win over
    the saved ones (from the next window on). The restored map must be plausible next to
    ``sanity_ref``.

    Raises
    ------
    Exception
        Whatever makes the state unusable (StateError for a structural mismatch).
    """
    state = dict(payload['pipeline'])
    saved = dict(state.get('config') or {})
    for key in STRUCTURAL:
        if key in saved and saved[key] != getattr(config, key):
            raise StateError(f'saved with {key}={saved[key]!r}, now '
                             f'{getattr(config, key)!r}')
    # Warm-up is a publishing policy, not part of the accumulators: today's wins.
    saved['warmup_windows'] = config.warmup_windows
    saved['gravity_warmup_windows'] = config.gravity_warmup_windows
    saved['min_reference_g'] = config.min_reference_g
    # So is the prior's spread (the profile, prior_offset_std_g, prior_gain_std): the
    # filter keeps its restored posterior, and its refits use today's prior.
    for key in ('offset_std_g', 'gain_std'):
        value = getattr(config, key)
        saved[key] = list(value) if isinstance(value, tuple) else value
    state['config'] = saved
    pipeline = StreamingPipeline(config, prior)
    pipeline.set_state(state)
    # Parameters given now win over the saved tunables (from the next window on).
    for name, setter in TUNABLE.items():
        getattr(pipeline, setter)(getattr(config, name))
    check_plausible(pipeline.calibration, sanity_ref, 'state file calibration')
    return pipeline


class CalibratorState:
    """One calibrator's state file: its lock, the restore at start, the saves and their count.

    Parameters
    ----------
    fq_name : str
        The node's fully qualified name: the default file's name, and the owner a file
        must name to be restored (never another node's state).
    state_file : str
        The ``state_file`` parameter (empty: ``$ROS_HOME/accel_selfcal/<node>_state.json``,
        a legacy file there adopted first).
    logger
        Where warnings go (``warning``, ``info`` and ``error``, rclpy's or alike).
    """

    def __init__(self, fq_name, state_file, logger):
        self.fq_name = fq_name
        if not state_file:
            adopt_legacy(fq_name)
        self.store = StateStore(state_file or default_state_path(fq_name))
        self._log = logger
        #: Saves that succeeded and that failed; the last failure's reason (None: the
        #: last save succeeded); the wall time of the last success (None: never).
        self.saves = 0
        self.save_failures = 0
        self.save_error = None
        self.last_save = None

    @property
    def path(self):
        """Return the state file's path."""
        return self.store.path

    def lock(self):
        """Lock the file (StateLocked: another calibrator uses it; a start-up error).

        A folder that cannot be locked is a warning: saves will fail, nothing is shared.
        """
        if not self.store.lock():
            self._log.warning(f'cannot lock {self.store.path} (folder not writable?): '
                              f'saves will fail, nothing is shared')
        elif self.store.removed_tmp:
            self._log.info(f'removed {len(self.store.removed_tmp)} temporary file(s) of '
                           f'interrupted saves')

    def unlock(self):
        """Release the lock."""
        self.store.unlock()

    def restore(self, config, prior, sanity_ref):
        """Return the pipeline restored from the file, or None (no file, or unusable).

        An unusable file is moved aside (``quarantine``) with a warning, never fatal.

        Raises
        ------
        StateError
            If the file is another node's.
        """
        payload = self.store.load()
        self.store.check_owner(payload, self.fq_name)   # never another node's state
        if self.store.last_problem:
            self._log.warning(f'state file unusable, starting fresh: '
                              f'{self.store.last_problem}')
            return None
        if payload is None:
            return None
        try:
            pipeline = restored_pipeline(payload, config, prior, sanity_ref)
        except Exception as exc:  # noqa: BLE001 - any unusable state is moved aside, never fatal
            where = self.store.quarantine(str(exc))
            self._log.warning(f'state file incompatible ({exc}); moved aside to {where}, '
                              f'starting fresh')
            return None
        self._log.info(f'restored calibration state from {self.store.path}')
        return pipeline

    def save(self, payload):
        """Save ``payload`` now (atomically); return the file's path.

        Raises
        ------
        OSError, StateError
            If the state cannot be written.
        """
        self.store.save(payload)
        self.last_save = time.time()
        return self.store.path

    def save_logged(self, make_payload):
        """Save ``make_payload()``; return ``(ok, message)``.

        A failure is logged (once a minute), counted, and kept as :attr:`save_error`
        (diagnostics raise to WARN while it stands).
        """
        try:
            self.save(make_payload())
        except (OSError, StateError) as exc:
            self.save_failures += 1
            self.save_error = str(exc)
            self._log.error(f'could not save the calibration state: {exc}',
                            throttle_duration_sec=60.0)
            return False, str(exc)
        self.save_error = None
        self.saves += 1
        return True, f'saved to {self.store.path}'

    def values(self):
        """Return the diagnostics values of the file and its saves."""
        return {'state_file': str(self.store.path),
                'last_save_unix_s': self.last_save or 'never',
                'saves': self.saves, 'save_failures': self.save_failures,
                'last_save_error': self.save_error or 'none'}
