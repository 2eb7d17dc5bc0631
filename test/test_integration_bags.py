"""Integration tests driven by the bundled bags in bags/ (launch-free, in-process).

Each recorded bag is replayed through the real CalibratorNode (``replay_bag``) and the
output is evaluated (``evaluate_recording``, what ``accel-selfcal evaluate`` prints);
the figures must agree with the core pipeline's and stay within bounds derived from the
prior (never worse than where the calibration starts).
The detector is checked against the labels, ``window_size`` and ``threshold`` are
retuned through the parameter services while a bag streams into an in-process
CalibratorNode, and the ``faults`` bag must be survived with every drop counted.

Regenerate the bags with ``python -m accel_selfcal.tools.make_bags`` (bags/README.md).
"""
from pathlib import Path

import numpy as np
import pytest

from spinning import spin_until

rclpy = pytest.importorskip('rclpy')

from rcl_interfaces.srv import SetParameters  # noqa: E402
from rclpy.parameter import Parameter  # noqa: E402
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy  # noqa: E402
from rosbags.highlevel import AnyReader  # noqa: E402
from sensor_msgs.msg import Imu  # noqa: E402
from std_msgs.msg import Bool, Float64MultiArray  # noqa: E402

from accel_selfcal.bag import read_recording, schema  # noqa: E402
from accel_selfcal.bag.writer import typestore  # noqa: E402
from accel_selfcal.core.calibration import CalibrationMap  # noqa: E402
from accel_selfcal.core.pipeline import PipelineConfig, StreamingPipeline  # noqa: E402
from accel_selfcal.evaluation import evaluate_recording  # noqa: E402
from accel_selfcal.ros.calibrator_node import CalibratorNode, make_executor  # noqa: E402
from accel_selfcal.ros.conversions import calibrated_qos  # noqa: E402
from accel_selfcal.ros.replayer import node_calibration, replay_bag  # noqa: E402
from accel_selfcal.tools import make_bags  # noqa: E402

pytestmark = [pytest.mark.ros]

BAGS = Path(__file__).resolve().parents[1] / 'bags'
RECORDED = tuple(make_bags.RECORDED)
#: Bags whose whole replay through the node is slow by nature (tens of thousands of
#: messages): their replay tests run in `make test-all`; the rotational bag's in `make test`.
LONG = ('showcase', 'drift')


def _bags(names, marks=None):
    """Return pytest params of ``names``, the long bags marked slow (and ``marks[name]``)."""
    marks = marks or {}
    return [pytest.param(n, marks=[*((pytest.mark.slow,) if n in LONG else ()),
                                   *marks.get(n, ())]) for n in names]


PERIOD_NS = make_bags.PERIOD_NS

#: The figures compared between the replayed bag and the bag itself.
FIGURES = ('error_vs_truth_g', 'error_vs_reference_g', 'lying_error_g', 'still_window_error_g')
#: The detector's agreement with the labels in the same run (batch detector, streaming
#: flags of the node); the bounds are 0.05 below. The six poses have no activity label.
AGREEMENT = {'showcase': (0.9692, 0.9371), 'drift': (0.9965, 0.7806)}


def bag(name):
    """Return the path of bags/NAME; skip the test when it is not there."""
    path = BAGS / name
    if not (path / 'metadata.yaml').is_file():
        pytest.skip(f'bags/{name} is missing: regenerate it with '
                    f'`python -m accel_selfcal.tools.make_bags {name}`')
    return path


@pytest.fixture(scope='module')
def replayed(tmp_path_factory):
    """Return replay(name) -> (ReplayResult, Recording of the output), each bag once."""
    cache = {}
    root = tmp_path_factory.mktemp('replayed')

    def replay(name):
        if name not in cache:
            src = bag(name)
            out = root / name
            result = replay_bag(src, out, overrides={'state_file': str(root / f'{name}.json')})
            cache[name] = (result, read_recording(out))
        return cache[name]
    return replay


# -- the bundled bags themselves ---------------------------------------------------------

def test_bags_fit_the_size_budget():
    if not BAGS.is_dir():
        pytest.skip('bags/ is missing: regenerate with `python -m accel_selfcal.tools.make_bags`')
    total = sum(f.stat().st_size for f in BAGS.rglob('*') if f.is_file())
    assert total <= 30 * 1024 * 1024
    assert (BAGS / 'README.md').is_file()


@pytest.mark.parametrize('name', RECORDED)
def test_recorded_bags_have_exact_stamps_and_paired_truth(name):
    rec = read_recording(bag(name))
    n = len(rec)
    assert n > 1000
    assert np.array_equal(rec.t_ns,
                          make_bags.START_NS + np.arange(n, dtype=np.int64) * PERIOD_NS)
    assert rec.raw.dtype == np.uint8
    assert rec.truth_g is not None and not rec.meta.get('truth_unpaired')
    assert rec.labels is not None and '' not in set(rec.labels.tolist())
    assert rec.factory is not None and rec.meta['topics'][schema.FACTORY_TOPIC] == 1
    assert rec.meta['scenario'] == make_bags.RECORDED[name][0]
    assert rec.meta['seed'] == make_bags.SEED
    # the truth pairs with the raw counts: the sensor's own map, applied to the truth,
    # lands within a few counts of the raw sample (quantisation, noise, temperature)
    cal = rec.true_calibration
    predicted = cal.inverse(rec.truth_g)
    assert np.median(np.abs(predicted - rec.raw)) < 2.0


# -- replay and evaluate ------------------------------------------------------------------

@pytest.mark.parametrize('name', _bags(RECORDED))
def test_replay_answers_every_sample_finite(name, replayed):
    result, out = replayed(name)
    n = len(out)
    assert result.lost == 0 and result.undecodable == 0
    assert result.messages_in == n == result.calibrated_out
    assert result.windows_out >= n // 100 and result.active_out >= 1   # on change
    assert out.calibrated is not None and out.calibrated.shape == (n, 3)
    assert np.all(np.isfinite(out.calibrated))
    assert out.active is not None and out.active.shape == (n,)
    assert out.meta['final_calibration'] is not None
    # the bag's temperature reached the calibrator, each value before the next sample
    sent = out.meta['topics'][schema.TEMPERATURE_TOPIC]
    assert sent == (n + 19) // 20 and result.temperatures_in == result.temperatures_held == sent


# drift: an xfail until issue 28 (one map for a temperature cycle); with the bag's
# temperature the fit's temperature model takes the cycle and it passes
@pytest.mark.parametrize('name', _bags(RECORDED))
def test_evaluate_figures_within_bounds(name, replayed):
    """Bounds derived from what the node and the methods promise, not from one run.

    - the node is a thin adapter over the core pipeline: the replayed ``/accel/calibrated``
      gives the same figures as the StreamingPipeline run over the bag's raw counts from
      the same (factory) prior, to rounding; the batch methods see the same counts, so
      their figures are identical;
    - ours never ends worse than the prior it starts from (the factory calibration): not
      against the truth, and not in GGIR's still-window error, which is the gravity
      fit's own acceptance test;
    - the rotational reference beats the datasheet's nominal map.
    """
    _, out = replayed(name)
    reference = None if name == 'rotational' else read_recording(bag('rotational'))
    methods = ('gietzelt2008', 'gravity', 'streaming', 'factory', 'nominal')
    report = evaluate_recording(out, reference=reference, methods=methods).report
    own = evaluate_recording(read_recording(bag(name)), reference=reference,
                             methods=methods).report
    assert report['streaming_source'] == 'bag'       # the node's own output was judged
    assert own['streaming_source'] == 'pipeline'
    assert report['samples'] == len(out)
    for method in methods:
        entry, core = report['methods'][method], own['methods'][method]
        assert entry['error'] is None, entry['error']
        for key in FIGURES:
            if core[key] is None:
                assert entry[key] is None, (method, key)
            else:
                assert entry[key] == pytest.approx(core[key], rel=1e-9, abs=1e-12), \
                    (method, key)
    methods = report['methods']
    prior = methods['factory']
    for ours in ('gravity', 'streaming'):
        for key in ('error_vs_truth_g', 'still_window_error_g'):
            assert methods[ours][key] <= prior[key] + 1e-9, (ours, key)
        # ours beats the paper's method against the truth, batch and streaming
        assert methods[ours]['error_vs_truth_g'] < methods['gietzelt2008']['error_vs_truth_g']
    if reference is not None:
        assert report['reference_vs_truth_g'] < methods['nominal']['error_vs_truth_g']
    detector = report['detector']
    if name in AGREEMENT:
        batch, streaming = AGREEMENT[name]
        assert detector['agreement_with_labels'] >= batch - 0.05
        assert detector['streaming_agreement_with_labels'] >= streaming - 0.05
    else:
        assert detector['agreement_with_labels'] is None


#: Share of samples the node flags active, per label, in the same run (streaming flags
#: of the replayed bags): (walk, lie, sit). Bounds: walk at least 0.05 below, lie and
#: sit at most 0.05 above. In drift the node flags a quarter of the lying on the table
#: active (most in the first long rest, while its estimate of the deviation level is
#: young); the batch detector flags almost none (agreement 0.997), so the bound
#: records today's streaming behaviour, reported to the core's owner.
ACTIVE_SHARE = {'showcase': (1.0, 0.010, 0.070), 'drift': (0.999, 0.239, 0.065)}


@pytest.mark.parametrize('name', _bags(ACTIVE_SHARE))
def test_detector_walking_active_lying_passive(name, replayed):
    _, out = replayed(name)
    labels = np.asarray([str(v).split(':', 1)[0] for v in out.labels])
    active = np.asarray(out.active, dtype=bool)
    walk, lie, sit = ACTIVE_SHARE[name]
    assert active[labels == 'walk'].mean() >= walk - 0.05
    assert active[labels == 'lie'].mean() <= lie + 0.05
    assert active[labels == 'sit'].mean() <= sit + 0.05
    # walking is flagged far more than lying: the flag means something
    assert active[labels == 'walk'].mean() > 2 * active[labels == 'lie'].mean() + 0.3


# -- streaming into an in-process node -----------------------------------------------------

class Streamer:
    """A node that feeds raw CDR messages to an in-process CalibratorNode, one at a time.

    One message in flight: publish, then spin until the calibrator has received it (and,
    if it publishes, until both answers are here), so nothing is lost and the n-th answer
    belongs to a known message.
    """

    def __init__(self, context, calibrator, factory=None):
        self.node = rclpy.create_node('bag_streamer', context=context)
        self.cal = calibrator
        self.executor = make_executor(context)
        self.executor.add_node(calibrator)
        self.executor.add_node(self.node)
        reliable = QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE)
        self.pub = self.node.create_publisher(Imu, 'accel/raw', reliable)
        latched = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE,
                             durability=DurabilityPolicy.TRANSIENT_LOCAL)
        self.factory_pub = self.node.create_publisher(Float64MultiArray,
                                                      'accel/factory_calibration', latched)
        self.calibrated, self.active = [], []
        self.node.create_subscription(Imu, 'accel/calibrated', self.calibrated.append,
                                      calibrated_qos(), raw=True)
        self.node.create_subscription(Bool, 'accel/active', self.active.append,
                                      calibrated_qos(), raw=True)
        assert self.spin_until(lambda: self.cal.count_subscribers('accel/raw') > 0 and
                               self.pub.get_subscription_count() > 0, 5.0)
        if factory is not None:
            msg = Float64MultiArray()
            msg.data = [float(v) for v in np.concatenate([factory.offset,
                                                          factory.sensitivity])]
            self.factory_pub.publish(msg)
            assert self.spin_until(lambda: node_calibration(self.cal).method == 'factory',
                                   5.0)

    def spin_until(self, cond, timeout):
        return spin_until(self.executor, cond, timeout, period=0.01)

    def send(self, data):
        before = self.cal.counters()
        self.pub.publish(data)
        assert self.spin_until(lambda: self.cal.counters()['received'] > before['received'],
                               5.0), 'the calibrator did not receive a message'
        published = self.cal.counters()['published']
        assert self.spin_until(lambda: len(self.calibrated) >= published and
                               len(self.active) >= published, 5.0), 'answers missing'

    def set_parameters(self, **values):
        client = self.node.create_client(
            SetParameters, f'{self.cal.get_fully_qualified_name()}/set_parameters')
        assert self.spin_until(client.service_is_ready, 5.0)
        request = SetParameters.Request()
        request.parameters = [Parameter(k, value=v).to_parameter_msg()
                              for k, v in values.items()]
        future = client.call_async(request)
        assert self.spin_until(future.done, 5.0)
        return future.result().results

    def close(self):
        self.cal.destroy_node()
        self.node.destroy_node()
        self.executor.shutdown(timeout_sec=1.0)


def _calibrator(context, tmp_path, prior=None):
    # the per-sample flag (active_per_sample, the form before release 3): these tests
    # pair every calibrated message with its flag by order and compare with the core
    overrides = [Parameter('state_file', value=str(tmp_path / 'state.json')),
                 Parameter('active_per_sample', value=True)]
    if prior is not None:
        overrides += [Parameter('prior_offset', value=[float(v) for v in prior.offset]),
                      Parameter('prior_sensitivity',
                                value=[float(v) for v in prior.sensitivity])]
    return CalibratorNode(context=context, parameter_overrides=overrides)


def test_retuning_window_and_threshold_mid_bag(ros_context, tmp_path):
    rec = read_recording(bag('showcase'))
    # sitting, walking (500-600 s) and sitting again: 440 s to 640 s of the bag
    lo, change, hi = 440 * 20, 540 * 20, 640 * 20
    raw = np.asarray(rec.raw[lo:hi], dtype=float)
    msgs = schema.encode_imu_block(rec.t_ns[lo:hi], raw, schema.DEFAULT_FRAME_ID)
    defaults = PipelineConfig()
    new_window, new_threshold = defaults.window_size // 2, defaults.threshold * 2.0
    # The prior comes from parameters: a factory calibration taken over at run time is
    # applied to learner state made with the nominal prior, which shifts the gravity
    # fit by about 1e-5 g later on (reported), and this test compares exactly.
    prior = CalibrationMap(rec.factory.offset, rec.factory.sensitivity, method='prior')
    s = Streamer(ros_context, _calibrator(ros_context, tmp_path, prior=prior))
    try:
        for i in range(change - lo):
            s.send(msgs[i].tobytes())
        results = s.set_parameters(window_size=new_window, threshold=new_threshold)
        assert all(r.successful for r in results), [r.reason for r in results]
        rejected = s.set_parameters(window_size=1)  # (0 now means: from window_seconds)
        assert not rejected[0].successful and rejected[0].reason
        for i in range(change - lo, hi - lo):
            s.send(msgs[i].tobytes())
        counters = s.cal.counters()
    finally:
        s.close()
    n = hi - lo
    assert counters['published'] == n and len(s.active) == n
    flags = np.array([bytes(m)[4] == 1 for m in s.active])   # CDR header, then the bool
    got = _accel(s.calibrated)
    # the reference: the core pipeline with the same prior, retuned at the same sample
    ref = StreamingPipeline(PipelineConfig(), prior)
    g_before, before = ref.process(raw[:change - lo])
    ref.set_window_size(new_window)
    ref.set_threshold(new_threshold)
    g_after, after = ref.process(raw[change - lo:])
    assert np.array_equal(flags, np.concatenate([before, after]))
    assert np.allclose(got, np.concatenate([g_before, g_after]), rtol=0, atol=1e-9)
    # ...and the change mattered: an untouched pipeline flags differently after it
    untouched = StreamingPipeline(PipelineConfig(), prior)
    _, plain = untouched.process(raw)
    assert np.array_equal(flags[:change - lo], plain[:change - lo])
    assert not np.array_equal(flags[change - lo:], plain[change - lo:])


def _accel(messages):
    """Return linear_acceleration (K, 3) of serialized little-endian Imu messages."""
    # the last 12 float64 of an Imu: linear_acceleration (3), then its covariance (9)
    return np.array([np.frombuffer(bytes(m)[-96:-72], '<f8') for m in messages]).reshape(-1, 3)


def _bag_messages(path, topic):
    with AnyReader([path], default_typestore=typestore()) as reader:
        conns = [c for c in reader.connections if c.topic == topic]
        return [bytes(data) for _, _, data in reader.messages(connections=conns)]


def _expected_counts():
    expected = {}
    for kind, _ in make_bags.FAULTS.values():
        expected[kind] = expected.get(kind, 0) + 1
    return expected


def test_faults_bag_replayed_without_crash_every_drop_counted(replayed):
    result, out = replayed('faults')
    expected = _expected_counts()
    counters = result.counters
    assert result.lost == 0
    assert result.undecodable == expected.pop('malformed')    # never published
    for kind, count in expected.items():
        assert counters[kind] == count, kind
    drops = sum(v for k, v in expected.items() if k != 'gap')
    assert result.calibrated_out == result.messages_in - drops == counters['published']
    cal = out.meta['calibrated_stream']['calibrated'] if out.calibrated is None \
        else out.calibrated
    assert np.all(np.isfinite(cal)) and len(cal) == result.calibrated_out


def test_faults_bag_streamed_raw_into_a_node_counts_malformed_too(ros_context, tmp_path):
    path = bag('faults')
    messages = _bag_messages(path, schema.RAW_TOPIC)
    rec = read_recording(path)
    expected = _expected_counts()
    s = Streamer(ros_context, _calibrator(ros_context, tmp_path), factory=rec.factory)
    try:
        for data in messages:
            s.send(data)
        counters = s.cal.counters()
    finally:
        s.close()
    assert counters['received'] == len(messages)
    for kind, count in expected.items():
        assert counters[kind] == count, kind
    drops = sum(v for k, v in expected.items() if k != 'gap')
    assert counters['published'] == len(messages) - drops == len(s.calibrated)
    values = _accel(s.calibrated)
    assert values.shape == (len(s.calibrated), 3) and np.all(np.isfinite(values))
