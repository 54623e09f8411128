"""tools/benchmark_stream.py end to end at a tiny size (CPU config's model, 64x160 input,
no circle NMS: numba's first compile would dominate), and its ratio arithmetic."""
import pytest


def test_ratios(load_tool):
    tool = load_tool('benchmark_stream')
    r = tool.ratios(stream_ms=30.0, full_ms=120.0, encode_ms=25.0)
    assert r == {'stream_over_full': pytest.approx(0.25),
                 'stream_over_encode': pytest.approx(1.2)}


@pytest.mark.parametrize('bf16', [False, True])
def test_main_tiny(load_tool, capsys, bf16):
    tool = load_tool('benchmark_stream')
    res = tool.main(['--bf16'] * bf16 + [
                     '--threads', '1', '--iters', '2', '--warmup', '0', '--img-size', '64',
                     '160', '--src-size', '72', '128', '--e2e-frames', '5', '--key-every',
                     '2', '--radar-points', '4', '--cfg-options',
                     'model.pts_bbox_head.test_cfg.circle_nms_radius=None',
                     'model.pts_bbox_head.decoder.num_layers=1'])
    out = capsys.readouterr().out
    assert res['input_hw'] == (64, 160) and res['frames'] == 4 and res['bf16'] == bf16
    assert res['e2e_encoder_calls'] == 5 and res['e2e_keys'] == 2     # frames 1 and 3
    for key in ('stream_ms', 'full_ms', 'encode_ms', 'e2e_fps', 'decode_ms'):
        assert res[key] > 0, key
    assert res['stream_over_full'] == pytest.approx(res['stream_ms'] / res['full_ms'])
    assert 'ratio streaming / full' in out and 'image encoder calls: 5' in out


def test_profile_head_prints_the_head_operators(load_tool, capsys):
    tool = load_tool('benchmark_stream')
    tool.main(['--threads', '1', '--iters', '1', '--warmup', '0', '--img-size', '64', '160',
               '--src-size', '72', '128', '--e2e-frames', '2', '--radar-points', '4',
               '--profile-head', '2', '--profile-rows', '1000', '--cfg-options',
               'model.pts_bbox_head.test_cfg.circle_nms_radius=None',
               'model.pts_bbox_head.decoder.num_layers=1'])
    out = capsys.readouterr().out
    table = out.split('head part of 2 key frames')[1]
    assert 'aten::' in table and 'Self CPU' in table
    # the encoder is not in the head part: no convolution of the 3-channel input (every
    # row; the image itself is there, viewed for the metas)
    rows = [r for r in table.splitlines() if '[1, 3, 64, 160]' in r]
    assert rows and not [r for r in rows if 'convolution' in r]
