"""/accel/temperature in bags (issue 28): read, interpolated per sample, used by calibrate.

The reader puts a bag's sensor_msgs/Temperature messages on the raw samples' stamps
(linear in between, held at the ends; undecodable or non-finite ones counted in
``meta['dropped']``); a bag without the topic reads as before. The bundled drift bag
carries the simulated world's 1 Hz body thermistor, and ``calibrate --json`` reports it
and weighs the temperature model. A replay hands the messages to the real calibrator
node, which takes each before the next raw sample, so the node's output equals the
core pipeline's given the same temperatures at the same samples.
"""
import json
import math
from pathlib import Path

import numpy as np
import pytest

from accel_selfcal import cli
from accel_selfcal.bag import BagWriter, read_recording, schema, write_recording
from accel_selfcal.bag.writer import typestore
from accel_selfcal.evaluation import temperature_steps
from accel_selfcal.sim.scenarios import simulate, temperature_c

BAGS = Path(__file__).resolve().parents[1] / 'bags'
T0 = 1_000_000_000
PERIOD = 50_000_000


def _temperature_cdr(t_ns, degc, frame_id='accel_link'):
    store = typestore()
    header = store.types['std_msgs/msg/Header'](
        stamp=store.types['builtin_interfaces/msg/Time'](sec=int(t_ns) // 10**9,
                                                         nanosec=int(t_ns) % 10**9),
        frame_id=frame_id)
    msg = store.types[schema.TEMPERATURE_TYPE](header=header, temperature=float(degc),
                                               variance=0.0)
    return bytes(store.serialize_cdr(msg, schema.TEMPERATURE_TYPE))


def _bag_with_temperature(path, rec, temps, factory=True):
    """Write rec's raw counts (stamped T0 + k * 50 ms) and ``temps`` [(t_ns, cdr)]."""
    n = len(rec)
    t = T0 + np.arange(n, dtype=np.int64) * PERIOD
    rows = schema.encode_imu_block(t, np.asarray(rec.raw, dtype=float))
    store = typestore()
    with BagWriter(path) as bag:
        bag.add_topic(schema.RAW_TOPIC, schema.IMU_TYPE)
        bag.add_topic(schema.TEMPERATURE_TOPIC, schema.TEMPERATURE_TYPE)
        if factory:
            bag.add_topic(schema.FACTORY_TOPIC, schema.FLOAT64_ARRAY_TYPE)
            fac = rec.factory
            msg = store.types[schema.FLOAT64_ARRAY_TYPE](
                layout=store.types['std_msgs/msg/MultiArrayLayout'](dim=[], data_offset=0),
                data=np.concatenate([fac.offset, fac.sensitivity]).astype(np.float64))
            bag.write(schema.FACTORY_TOPIC, T0,
                      store.serialize_cdr(msg, schema.FLOAT64_ARRAY_TYPE))
        pending = sorted(temps, key=lambda item: item[0])
        for k in range(n):
            while pending and pending[0][0] <= t[k]:
                stamp, data = pending.pop(0)
                bag.write(schema.TEMPERATURE_TOPIC, stamp, data)
            bag.write(schema.RAW_TOPIC, int(t[k]), rows[k].tobytes())
        for stamp, data in pending:
            bag.write(schema.TEMPERATURE_TOPIC, stamp, data)
    return t


def test_numpy_temperature_decode_equals_rosbags():
    store = typestore()
    for frame in ('', 'a', 'accel_link', 'x' * 8, 'robot/imu_link_12'):
        data = _temperature_cdr(12_345_678_901, 36.625, frame)
        t, degc, var, ok = schema.decode_temperature_at(np.frombuffer(data, np.uint8), [0],
                                                        len(data))
        msg = store.deserialize_cdr(data, schema.TEMPERATURE_TYPE)
        assert ok[0] and len(data) == schema.temperature_message_size(len(frame) + 1)
        assert t[0] == msg.header.stamp.sec * 10**9 + msg.header.stamp.nanosec
        assert (degc[0], var[0]) == (msg.temperature, msg.variance)


def test_reader_interpolates_holds_the_ends_and_counts_bad_messages(tmp_path):
    rec = simulate('showcase', seed=3, duration=20.0)       # 400 samples, 1 s .. 20.95 s
    good = [(T0 + 2 * 10**9, 30.0), (T0 + 4 * 10**9, 32.0), (T0 + 10 * 10**9, 29.0)]
    temps = [(t, _temperature_cdr(t, v)) for t, v in good]
    temps.append((T0 + 5 * 10**9, _temperature_cdr(T0 + 5 * 10**9, math.nan)))  # dropped
    temps.append((T0 + 6 * 10**9, b'\x00\x01\x00\x00' + b'\xff' * 9))        # malformed
    temps.append((T0 + 7 * 10**9, _temperature_cdr(T0 + 7 * 10**9, 31.0, 'other')))
    t = _bag_with_temperature(tmp_path / 'bag', rec, temps)
    back = read_recording(tmp_path / 'bag')
    stamps = [T0 + 2 * 10**9, T0 + 4 * 10**9, T0 + 7 * 10**9, T0 + 10 * 10**9]
    values = [30.0, 32.0, 31.0, 29.0]
    want = np.interp(t.astype(float), np.asarray(stamps, float), values)
    np.testing.assert_allclose(back.temperature, want, rtol=0, atol=1e-12)
    assert back.temperature[0] == 30.0 and back.temperature[-1] == 29.0   # held
    assert back.temperature[t.tolist().index(T0 + 3 * 10**9)] == pytest.approx(31.0)
    assert back.meta['dropped']['temperature'] == 2
    assert back.meta['temperature'] == schema.TEMPERATURE_TOPIC
    msgs = back.meta['temperature_messages']
    assert msgs['degc'].tolist() == values and msgs['t_ns'].tolist() == stamps
    # the longest stretch without a reading: the hold from 10 s to the last sample (19.95 s)
    assert msgs['max_gap_s'] == pytest.approx(9.95)
    # where a replay gives each to the calibrator: before the first sample after it
    assert msgs['sample_index'].tolist() == [41, 81, 141, 201]
    assert temperature_steps(back) == list(zip([41, 81, 141, 201], values))
    # the iterating path reads the same
    slow = read_recording(tmp_path / 'bag', fast=False)
    np.testing.assert_array_equal(slow.temperature, back.temperature)


def test_a_bag_without_the_topic_reads_as_before(tmp_path):
    rec = simulate('showcase', seed=3, duration=10.0)
    write_recording(tmp_path / 'bag', rec)
    back = read_recording(tmp_path / 'bag')
    assert back.temperature is None
    assert 'temperature' not in back.meta and 'temperature_messages' not in back.meta
    assert 'temperature' not in back.meta['dropped']
    assert temperature_steps(back) == []


def _drift_bag():
    path = BAGS / 'drift'
    if not (path / 'metadata.yaml').is_file():
        pytest.skip('bags/drift is missing: regenerate it with '
                    '`python -m accel_selfcal.tools.make_bags drift`')
    return path


def test_the_drift_bag_carries_the_simulators_temperature():
    rec = read_recording(_drift_bag())
    msgs = rec.meta['temperature_messages']
    n = len(rec)
    assert len(msgs['t_ns']) == n // 20                                  # 1 Hz
    assert np.array_equal(msgs['t_ns'], T0 + np.arange(n // 20) * 10**9)
    sim = temperature_c(rec)           # from the knots in the bag's recording record
    last = (n // 20 - 1) * 20          # the last message's sample; held after it
    np.testing.assert_allclose(rec.temperature[:last + 1], sim[:last + 1], rtol=0,
                               atol=1e-9)
    assert np.abs(rec.temperature[last:] - sim[last:]).max() < 0.05
    assert sim.max() - sim.min() > 10.0          # the cycle the temperature model needs


def test_calibrate_the_drift_bag_reports_and_weighs_the_temperature(capsys):
    path = _drift_bag()
    status = cli.main(['calibrate', str(path), '--method', 'gravity', '--json'])
    out = json.loads(capsys.readouterr().out)
    assert status == 0
    rec = read_recording(path)
    sim = temperature_c(rec)
    temp = out['temperature_c']
    assert temp['samples'] == len(rec)
    assert temp['min'] == pytest.approx(sim.min(), abs=0.05)
    assert temp['max'] == pytest.approx(sim.max(), abs=0.05)
    assert temp['median'] == pytest.approx(np.median(sim), abs=0.05)
    # the temperature models were candidates, weighed by their evidence; over a 15 degC
    # cycle the data choose one, and its offset slopes hold the simulated sensor's
    evidence = out['info']['model']['log_evidence']
    assert {'offset+gain+temperature', 'offset+gain+cross+temperature'} <= set(evidence)
    assert out['model']['chosen'] in evidence and 'temperature' in out['model']['chosen']
    slopes = out['temperature']
    assert slopes['used'] is True
    true_tc = np.asarray(rec.meta['sensor']['offset_tc_g_per_degc'])
    z = (np.asarray(slopes['offset_slope_g_per_degc']) - true_tc) \
        / np.asarray(slopes['offset_slope_sd_g_per_degc'])
    assert np.all(np.abs(z) < 3.0), z


def _pipeline_output(rec, steps):
    """Return the core pipeline's g on rec's raw counts, temperatures set at ``steps``."""
    from accel_selfcal.core.pipeline import PipelineConfig, StreamingPipeline
    pipeline = StreamingPipeline(PipelineConfig(), rec.factory)
    raw = np.asarray(rec.raw, dtype=float)
    out, lo, steps = [], 0, list(steps)
    while lo < raw.shape[0]:
        while steps and steps[0][0] <= lo:
            pipeline.set_temperature(steps.pop(0)[1])
        hi = steps[0][0] if steps else raw.shape[0]
        out.append(pipeline.process(raw[lo:hi])[0])
        lo = hi
    return np.concatenate(out)


@pytest.mark.ros
def test_replay_gives_the_calibrator_each_temperature_before_the_next_sample(tmp_path):
    from accel_selfcal.ros.replayer import replay_bag
    rec = simulate('showcase', seed=1, duration=60.0)
    # a steep 1 Hz ramp, every value new to the node: 20 -> 39.67 degC
    temps = [(T0 + j * 10**9, _temperature_cdr(T0 + j * 10**9, 20.0 + j / 3.0))
             for j in range(60)]
    _bag_with_temperature(tmp_path / 'in', rec, temps)
    result = replay_bag(tmp_path / 'in', tmp_path / 'out')
    assert result.temperatures_in == result.temperatures_held == 60
    assert result.to_dict()['temperatures_in'] == 60
    out = read_recording(tmp_path / 'out')
    assert out.meta['topics'][schema.TEMPERATURE_TOPIC] == 60            # copied
    steps = temperature_steps(read_recording(tmp_path / 'in'))
    assert [i for i, _ in steps] == [20 * j + 1 for j in range(60)]
    # the node, fed in the replay's order, is the pipeline given the same temperatures
    # at the same samples; without them the output differs (the node used them)
    np.testing.assert_allclose(out.calibrated, _pipeline_output(rec, steps), rtol=0,
                               atol=1e-12)
    assert np.abs(out.calibrated - _pipeline_output(rec, [])).max() > 1e-10
