"""Arithmetic of the benchmark tools (latency table, decoder parts) on fixed inputs."""
import pytest
import torch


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
    # each row's forward over its own image encoder: 17 / (8.5 + 1.7), 19 / 9.5
    assert 'forward / (backbone + neck) srcf: 1.67' in text
    assert 'forward / (backbone + neck) sparsebev: 2.00' in text


def test_table_iii_per_precision_rows_and_ratios(load_tool):
    """With --precision fp32 bf16 every config has a row per precision and the ratio of
    the first two configs is given at each precision, never across precisions."""
    tool = load_tool('benchmark_latency')
    row = dict(frames=4, median_ms=1.0, peak_mb=1.0, params_m=1.0, peak_kind='max RSS',
               parts_ms={})
    rows = [dict(row, name='srcf', precision='fp32', mean_ms=30.0),
            dict(row, name='srcf', precision='bf16', mean_ms=10.0),
            dict(row, name='sparsebev', precision='fp32', mean_ms=40.0),
            dict(row, name='sparsebev', precision='bf16', mean_ms=20.0)]
    text = tool.format_table_iii(rows, 'HEADER')
    assert [line.split()[0:2] for line in text.splitlines()[2:6]] == [
        ['srcf', '4'], ['srcf', '[bf16]'], ['sparsebev', '4'], ['sparsebev', '[bf16]']]
    assert 'ratio srcf / sparsebev: 0.75' in text
    assert 'ratio srcf [bf16] / sparsebev [bf16]: 0.50' in text
    assert text.count('ratio') == 2
    # a failed row (e.g. an op without a bf16 kernel) is listed, never timed or compared
    failed = dict(name='sparsebev', precision='bf16', error='RuntimeError: no bf16 kernel')
    text = tool.format_table_iii(rows[:3] + [failed], 'HEADER')
    assert 'sparsebev [bf16]' in text and 'FAILED: RuntimeError: no bf16 kernel' in text
    assert text.count('ratio') == 1 and 'ratio srcf / sparsebev: 0.75' in text
    assert 'sparsebev [bf16]: per-module' not in text


def test_precision_context(load_tool):
    import torch
    tool = load_tool('benchmark_latency')
    a = torch.ones(2, 2)
    with tool.precision_context('fp32', 'cpu'):
        assert (a @ a).dtype == torch.float32
    with tool.precision_context('bf16', 'cpu'):
        assert (a @ a).dtype == torch.bfloat16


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


def test_gpu_table_iii_script_times_every_tiny_method():
    """tools/gpu_table_iii.sh (Table III on a CUDA device) lists every method's tiny
    config, and only those, and asks for fp32, fp16 and bf16 by default."""
    import glob
    import re
    from pathlib import Path
    root = Path(__file__).resolve().parents[2]
    text = (root / 'tools' / 'gpu_table_iii.sh').read_text()
    listed = re.findall(r'^  (configs/\S+\.py)$', text, flags=re.M)
    tiny = sorted(str(Path(p).relative_to(root)) for p in
                  glob.glob(str(root / 'configs' / 'srcf_uav' / '*tiny*.py'))
                  + glob.glob(str(root / 'configs' / 'baselines' / '*tiny*.py')))
    assert sorted(listed) == tiny and len(tiny) == 6
    assert 'PRECISIONS:-fp32 fp16 bf16' in text and '--device cuda' in text


def test_export_onnx_compare_counts_and_gaps(load_tool):
    from mmdet3d.structures import LiDARInstance3DBoxes
    from mmengine.structures import InstanceData
    tool = load_tool('export_onnx')

    def det(scores, x):
        d = InstanceData()
        d.scores_3d = torch.tensor(scores)
        boxes = torch.zeros(len(scores), 9)
        boxes[:, 0] = torch.tensor(x)
        d.bboxes_3d = LiDARInstance3DBoxes(boxes, box_dim=9)
        return d

    c = tool.compare(det([0.9, 0.5], [1.0, 2.0]), det([0.9, 0.4], [1.0, 2.25]))
    assert c['count_equal'] and c['score_gap'] == pytest.approx(0.1)
    assert c['box_gap'] == pytest.approx(0.25)
    assert tool.compare(det([0.9], [1.0]), det([0.9, 0.4], [1.0, 2.0]))['count_equal'] is False
