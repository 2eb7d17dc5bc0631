"""CalibrationMap and check_plausible by value: construction checks, both apply paths, the
inverse, equality, the dict and params-file forms and every plausibility bound (from make
mutate's survivors)."""
import math

import numpy as np
import pytest
import yaml

from accel_selfcal.core import kernels
from accel_selfcal.core.calibration import (CalibrationMap, check_plausible,
                                            ImplausibleCalibration)

MAT = np.array([[1.0, 0.02, 0.0], [0.0, 1.0, -0.03], [0.01, 0.0, 0.99]])


def test_construction_checks_and_frozen_arrays():
    cal = CalibrationMap([128, 127, 129], [23.0, -22.0, 24.0], identified=[1, 0, 1])
    assert cal.identified == (True, False, True) and cal.method == 'unknown'
    assert not cal.offset.flags.writeable and not cal.sensitivity.flags.writeable
    assert cal.offset.dtype == np.float64
    for off, sens, match in (([1, 2], [1, 1, 1], 'offset must have 3 values, got 2'),
                             ([1, 2, 3], [1, 1, 1, 1], 'sensitivity must have 3 values'),
                             ([1, 2, float('nan')], [1, 1, 1], 'offset must be finite'),
                             ([1, 2, 3], [1, float('inf'), 1], 'sensitivity must be finite'),
                             ([1, 2, 3], [1, 0.0, 1], 'must be non-zero')):
        with pytest.raises(ValueError, match=match):
            CalibrationMap(off, sens)
    with pytest.raises(ValueError, match='finite 3x3'):
        CalibrationMap([0] * 3, [1] * 3, matrix=np.eye(2))
    with pytest.raises(ValueError, match='finite 3x3'):
        CalibrationMap([0] * 3, [1] * 3, matrix=np.full((3, 3), np.nan))
    m = CalibrationMap([0] * 3, [1] * 3, matrix=MAT)
    assert not m.matrix.flags.writeable
    assert CalibrationMap.identity() == CalibrationMap([0] * 3, [1] * 3, method='identity')
    assert CalibrationMap([0] * 3, [1] * 3).identified is None


def test_equality_is_by_value_and_ignores_info():
    a = CalibrationMap([1, 2, 3], [4, 5, 6], method='m', info={'x': 1})
    assert a == CalibrationMap([1, 2, 3], [4, 5, 6], method='m', info={'y': 2})
    assert a != CalibrationMap([1, 2, 3], [4, 5, 6], method='other')
    assert a != CalibrationMap([1, 2, 3.5], [4, 5, 6], method='m')
    assert a != CalibrationMap([1, 2, 3], [4, 5, 7], method='m')
    assert a != CalibrationMap([1, 2, 3], [4, 5, 6], method='m', identified=(1, 1, 1))
    assert a != CalibrationMap([1, 2, 3], [4, 5, 6], method='m', matrix=np.eye(3))
    b = CalibrationMap([1, 2, 3], [4, 5, 6], method='m', matrix=MAT)
    assert b == CalibrationMap([1, 2, 3], [4, 5, 6], method='m', matrix=MAT.copy())
    assert b != CalibrationMap([1, 2, 3], [4, 5, 6], method='m', matrix=np.eye(3))
    assert (a == 'map') is False and a.__eq__(3) is NotImplemented
    with pytest.raises(TypeError):
        hash(a)


@pytest.mark.parametrize('n', [1, 5, kernels.MIN_APPLY_SAMPLES + 3])
@pytest.mark.parametrize('matrix', [None, MAT])
def test_apply_and_inverse_by_hand(n, matrix):
    rng = np.random.default_rng(n)
    off, sens = np.array([128.0, 126.5, 131.0]), np.array([23.0, -21.5, 24.5])
    cal = CalibrationMap(off, sens, matrix=matrix)
    raw = rng.uniform(80, 180, (n, 3))
    want = (raw - off) / sens
    if matrix is not None:
        want = want @ matrix.T
    np.testing.assert_allclose(cal.apply(raw), want, rtol=1e-13, atol=1e-13)
    out = np.empty((n, 3))
    assert cal.apply(raw, out=out) is out
    np.testing.assert_allclose(out, want, rtol=1e-13, atol=1e-13)
    np.testing.assert_allclose(cal.inverse(want), raw, rtol=1e-12)
    u8 = np.clip(np.round(raw[:7]), 0, 255).astype(np.uint8)   # (the numpy path)
    w8 = (u8.astype(float) - off) / sens
    if matrix is not None:
        w8 = w8 @ matrix.T
    np.testing.assert_allclose(cal.apply(u8), w8, rtol=1e-13, atol=1e-13)
    np.testing.assert_allclose(cal.apply(raw[0]), want[0], rtol=1e-13)
    if n >= kernels.MIN_APPLY_SAMPLES and kernels.apply_kernel() is not None:
        with pytest.raises(ValueError, match='out must be float64'):
            cal.apply(raw, out=np.empty((n, 3), dtype=np.float32))
        with pytest.raises(ValueError, match='out must be float64'):
            cal.apply(raw, out=np.empty((n + 1, 3)))


def test_from_paper_and_from_factory_and_nominal():
    cal = CalibrationMap.from_paper([130.0, 126.0, 128.0], 11.5, [0.0, 0.1, -0.2])
    np.testing.assert_allclose(cal.offset, [130.0, 126.0 - 2.3, 128.0 + 4.6])
    np.testing.assert_allclose(cal.sensitivity, [23.0] * 3)
    assert cal.method == 'gietzelt2008'
    assert CalibrationMap.from_paper([0] * 3, 1, [0] * 3, method='x', info={'a': 1}).info == \
        {'a': 1}
    f = CalibrationMap.from_factory([128, 127, 129], [151, 149, 153])
    np.testing.assert_array_equal(f.offset, [128, 127, 129])
    np.testing.assert_array_equal(f.sensitivity, [23, 22, 24])
    assert f.method == 'factory'
    n = CalibrationMap.nominal(2.0)
    np.testing.assert_allclose(n.offset, 128.0)
    assert n.method == 'nominal'


def test_dict_round_trip_and_jsonable_info():
    cal = CalibrationMap([1, 2, 3], [4, 5, 6], method='gravity', matrix=MAT,
                         identified=(True, False, True),
                         info={'a': np.float64(0.5), 'b': np.array([1, 2]), 'c': np.int64(3),
                               'd': np.bool_(True), 'e': float('nan'), 'f': (1.5, [np.inf]),
                               7: 'seven'})
    d = cal.to_dict()
    assert d['method'] == 'gravity' and d['offset'] == [1.0, 2.0, 3.0]
    assert d['sensitivity'] == [4.0, 5.0, 6.0] and d['identified'] == [True, False, True]
    assert d['matrix'] == MAT.tolist()
    assert d['info'] == {'a': 0.5, 'b': [1, 2], 'c': 3, 'd': True, 'e': None,
                         'f': [1.5, [None]], '7': 'seven'}
    assert type(d['info']['c']) is int and type(d['info']['d']) is bool
    back = CalibrationMap.from_dict(d)
    assert back == cal and back.info == d['info']
    plain = CalibrationMap([1, 2, 3], [4, 5, 6]).to_dict()
    assert set(plain) == {'method', 'offset', 'sensitivity'}
    assert CalibrationMap.from_dict({'offset': [0] * 3, 'sensitivity': [1] * 3}).method == \
        'unknown'
    for bad in ({}, {'offset': [0] * 3}, None):
        with pytest.raises(ValueError, match='not a calibration map'):
            CalibrationMap.from_dict(bad)


def test_replace_keeps_the_rest():
    cal = CalibrationMap([1, 2, 3], [4, 5, 6], method='m', identified=(1, 1, 0),
                         info={'k': 1})
    new = cal.replace(method='n')
    assert new.method == 'n' and new.identified == (True, True, False) and new.info == {'k': 1}
    new.info['k'] = 2
    assert cal.info == {'k': 1}
    np.testing.assert_array_equal(cal.replace(offset=[0, 0, 0]).sensitivity, [4, 5, 6])


def test_params_yaml_gives_the_prior():
    cal = CalibrationMap([128.5, 127.0, 129.25], [23.0, 22.5, 24.0])
    doc = yaml.safe_load(cal.to_params_yaml())
    # the model it came from is written beside the prior (issue 25); no posterior sd
    # without a posterior
    assert doc == {'/**': {'ros__parameters': {'prior_offset': [128.5, 127.0, 129.25],
                                               'prior_sensitivity': [23.0, 22.5, 24.0],
                                               'prior_method': cal.method}}}
    doc = yaml.safe_load(cal.to_params_yaml('/w/a/accel_calibrator', input_units='g'))
    assert doc['/w/a/accel_calibrator']['ros__parameters']['input_units'] == 'g'


REF = CalibrationMap([128.0] * 3, [23.0] * 3, method='nominal')


@pytest.mark.parametrize('axis', [0, 1, 2])
def test_plausibility_bounds_are_inclusive_and_name_the_axis(axis):
    def with_axis(offset=128.0, sens=23.0):
        off, s = [128.0] * 3, [23.0] * 3
        off[axis], s[axis] = offset, sens
        return CalibrationMap(off, s)
    name = 'xyz'[axis]
    for sens in (2.3, 230.0, -2.3, -230.0):
        assert check_plausible(with_axis(sens=sens), REF) is not None
    for sens in (2.29, 230.1, -230.1):
        with pytest.raises(ImplausibleCalibration, match=f'{name} sensitivity'):
            check_plausible(with_axis(sens=sens), REF, what='state file')
    assert check_plausible(with_axis(offset=128.0 + 6 * 23.0), REF)
    assert check_plausible(with_axis(offset=128.0 - 6 * 23.0), REF)
    with pytest.raises(ImplausibleCalibration, match=f'state file: {name} offset .* more '
                                                     'than 6 g from 128'):
        check_plausible(with_axis(offset=128.0 + 6 * 23.0 + 0.01), REF, what='state file')
    with pytest.raises(ImplausibleCalibration, match=f'{name} offset'):
        check_plausible(with_axis(offset=128.0 - 6 * 23.0 - 0.01), REF)
    with pytest.raises(ImplausibleCalibration, match='the nominal'):
        check_plausible(with_axis(offset=1e6), REF)
    assert check_plausible(with_axis(sens=46.0), REF, max_gain_ratio=2.0)
    with pytest.raises(ImplausibleCalibration, match='factor 2 '):
        check_plausible(with_axis(sens=46.1), REF, max_gain_ratio=2.0)
    with pytest.raises(ImplausibleCalibration, match='more than 1 g'):
        check_plausible(with_axis(offset=128 + 23.5), REF, max_offset_g=1.0)


def test_plausible_matrix_singular_values():
    base = CalibrationMap([128.0] * 3, [23.0] * 3)
    for scale in (0.5, 2.0, 1.0):
        assert check_plausible(base.replace(matrix=np.eye(3) * scale), REF)
    for mat in (np.eye(3) * 0.49, np.eye(3) * 2.01, np.diag([1.0, 1.0, 0.4]),
                np.diag([2.5, 1.0, 1.0])):
        with pytest.raises(ImplausibleCalibration, match=r'singular values .* outside '
                                                         r'\[0.5, 2\]'):
            check_plausible(base.replace(matrix=mat), REF)
    assert math.isclose(float(np.linalg.svd(MAT, compute_uv=False).max()), 1.02, abs_tol=0.05)


def test_replace_and_factory_and_default_reason():
    cal = CalibrationMap([1, 2, 3], [4, 5, 6], method='m', matrix=MAT, identified=(1, 0, 1))
    new = cal.replace(offset=[0, 0, 0])
    assert new.method == 'm' and new.identified == (True, False, True)
    np.testing.assert_array_equal(new.matrix, MAT)
    assert cal.replace(sensitivity=[1, 1, 1]).matrix is not None
    for zero, one, match in (([1, 2], [1, 2, 3], 'zero_counts must have 3 values'),
                             ([1, 2, 3], [1, 2], 'one_g_counts must have 3 values')):
        with pytest.raises(ValueError, match=match):
            CalibrationMap.from_factory(zero, one)
    with pytest.raises(ImplausibleCalibration, match='^implausible calibration: x sens'):
        check_plausible(CalibrationMap([128.0] * 3, [1e-3] * 3), REF)


@pytest.mark.parametrize('dtype', ['>f8', '>i2', np.float16, bool, np.uint8, np.int32,
                                   np.float32])
def test_long_apply_takes_every_dtype_the_numpy_form_takes(dtype):
    # a long (N, 3) block goes to the compiled pass only in a dtype the kernel takes
    # (kernels.supports); any other dtype (non-native byte order, float16, bool) is mapped
    # by the numpy form, to the same numbers as its float64 copy
    n = kernels.MIN_APPLY_SAMPLES + 1
    raw = np.random.default_rng(3).uniform(0, 250, (n, 3))
    arr = (raw > 125) if dtype is bool else raw.astype(dtype)
    cal = CalibrationMap([128.0, 126.5, 131.0], [23.0, -21.5, 24.5], matrix=MAT)
    want = ((arr.astype(np.float64) - cal.offset) / cal.sensitivity) @ MAT.T
    got = cal.apply(arr)
    assert got.dtype == np.float64 and got.shape == (n, 3)
    np.testing.assert_allclose(got, want, rtol=1e-13, atol=1e-13)
    assert kernels.supports(dtype) is (np.dtype(dtype).isnative and np.dtype(dtype).kind in 'iu'
                                       or np.dtype(dtype) in (np.float32, np.float64))


def test_a_map_shares_no_memory_with_its_inputs():
    # the map is frozen: changing the caller's arrays afterwards must not change it, and
    # building it must not freeze the caller's arrays
    off, sens, mat = np.array([128.0, 127.0, 129.0]), np.array([23.0, 22.0, 24.0]), np.eye(3)
    cal = CalibrationMap(off, sens, matrix=mat)
    off[0], sens[1], mat[0, 1] = 999.0, 1.0, 0.5
    assert cal.offset.tolist() == [128.0, 127.0, 129.0]
    assert cal.sensitivity.tolist() == [23.0, 22.0, 24.0]
    assert cal.matrix.tolist() == np.eye(3).tolist()
    assert off.flags.writeable and sens.flags.writeable and mat.flags.writeable
    assert not cal.matrix.flags.writeable and not cal.offset.flags.writeable
    f = CalibrationMap.from_factory(off, off + 23.0)
    off[1] = 0.0
    assert f.offset[1] == 127.0


def test_inputs_of_any_shape_and_type_become_float_vectors():
    cal = CalibrationMap([[1, 2, 3]], [[4], [5], [6]], matrix=[[1, 0, 0], [0, 1, 0], [0, 0, 1]])
    assert cal.offset.shape == (3,) and cal.sensitivity.tolist() == [4.0, 5.0, 6.0]
    assert isinstance(cal.matrix, np.ndarray) and cal.matrix.dtype == np.float64
    assert cal.matrix.tolist() == np.eye(3).tolist() and not cal.matrix.flags.writeable
    for means, rel, match in (([1, 2], [0, 0, 0], 'means must have 3 values'),
                              ([1, 2, 3], [0, 0], 'rel_offset must have 3 values'),
                              ([1, 2, np.inf], [0, 0, 0], 'means must be finite'),
                              ([1, 2, 3], [0, np.nan, 0], 'rel_offset must be finite')):
        with pytest.raises(ValueError, match=f'^{match}'):
            CalibrationMap.from_paper(means, 11.5, rel)


def test_params_yaml_carries_the_posterior_sd_and_says_the_matrix_is_left_out():
    info = {'offset_sd_counts': [0.5, 0.25, 1.0], 'sensitivity_sd_counts': [0.125, 0.2, 0.3]}
    cal = CalibrationMap([128.0, 127.0, 129.0], [23.0, 22.0, 24.0], method='gravity',
                         info=info)
    text = cal.to_params_yaml()
    params = yaml.safe_load(text)['/**']['ros__parameters']
    assert params['prior_offset_sd'] == [0.5, 0.25, 1.0]
    assert params['prior_sensitivity_sd'] == [0.125, 0.2, 0.3]
    assert params['prior_method'] == 'gravity' and '#' not in text
    with_mat = cal.replace(matrix=MAT).to_params_yaml()
    assert yaml.safe_load(with_mat) == yaml.safe_load(text)
    assert ('    # the fit also has a 3x3 matrix (calibrate --json "matrix"): the\n'
            "    # calibrator's prior is per axis, so it starts without it\n") in with_mat
    plain = CalibrationMap([128.0] * 3, [23.0] * 3, info={'other': 1}).to_params_yaml()
    assert 'prior_offset_sd' not in plain and 'prior_sensitivity_sd' not in plain


@pytest.mark.parametrize('layout', ['F', 'strided', 'C'])
@pytest.mark.parametrize('matrix', [None, MAT])
def test_long_apply_of_any_layout_with_and_without_a_matrix(layout, matrix):
    n = kernels.MIN_APPLY_SAMPLES + 7
    raw = np.random.default_rng(5).uniform(0, 250, (n, 4))
    arr = {'F': np.asfortranarray(raw[:, :3]), 'strided': raw[:, 1:],
           'C': np.ascontiguousarray(raw[:, :3])}[layout]
    cal = CalibrationMap([128.0, 126.5, 131.0], [23.0, -21.5, 24.5], matrix=matrix)
    want = (np.asarray(arr, dtype=np.float64) - cal.offset) / cal.sensitivity
    if matrix is not None:
        want = want @ MAT.T
    np.testing.assert_allclose(cal.apply(arr), want, rtol=1e-13, atol=1e-13)
