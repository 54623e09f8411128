"""Arithmetic of the benchmark tools (latency table, decoder parts) on fixed inputs."""
import pytest


def test_latency_summary_mean_median_parts(load_tool):
    tool = load_tool('benchmark_latency')
    s = tool.summarize_latency([0.010, 0.030, 0.020, 0.040], {'backbone': 0.060})
    assert s['mean_ms'] == pytest.approx(25.0)
    assert s['median_ms'] == pytest.approx(25.0)      # even count: mean of the middle two
    assert s['parts_ms'] == {'backbone': pytest.approx(15.0)}
    assert tool.summarize_latency([0.3, 0.1, 0.2], {})['median_ms'] == pytest.approx(200.0)


def test_table_iii_ratio_and_shares(load_tool):
    tool = load_tool('benchmark_latency')
    rows = [dict(name='srcf', frames=4, mean_ms=17.0, median_ms=16.5, peak_mb=100.0,
                 params_m=30.0, peak_kind='max RSS', parts_ms={'backbone': 8.5, 'neck': 1.7}),
            dict(name='sparsebev', frames=4, mean_ms=19.0, median_ms=19.0, peak_mb=90.0,
                 params_m=28.0, peak_kind='max RSS', parts_ms={'backbone': 9.5})]
    text = tool.format_table_iii(rows, 'HEADER')
    lines = text.splitlines()
    assert lines[0] == 'HEADER'
    assert lines[2].split() == ['srcf', '4', '17.0', '16.5', '100', '30.0']
    assert 'ratio srcf / sparsebev: 0.89' in text
    shares = [line.split() for line in lines if line.startswith('  ')]
    assert shares[:2] == [['backbone', '8.50', '50.0', '%'], ['neck', '1.70', '10.0', '%']]
    assert shares[2] == ['backbone', '9.50', '50.0', '%']


def test_decoder_parts_medians_and_other(load_tool):
    tool = load_tool('benchmark_decoder')
    total, med = tool.median_parts([0.10, 0.30, 0.20],
                                   {'sampling': [0.05, 0.07, 0.06], 'mixing': [0.1, 0.1, 0.4]})
    assert total == pytest.approx(0.2)
    assert med['sampling'] == pytest.approx(0.06) and med['mixing'] == pytest.approx(0.1)
    assert med['other'] == pytest.approx(0.04)
    lines = tool.format_parts(med, total)
    assert [line.split()[0] for line in lines] == ['sampling', 'mixing', 'other']
    assert lines[0].split() == ['sampling', '60.0', 'ms', '30.0', '%']
    # parts' medians above the total: other is clamped at 0
    _, med = tool.median_parts([0.1], {'mixing': [0.2]})
    assert med['other'] == 0.0
