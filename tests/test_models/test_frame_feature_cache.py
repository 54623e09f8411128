"""FrameFeatureCache, and SRCFUAV(frame_cache_size) at test time: shared history frames are
encoded once, the detections stay those of the full recompute."""
import copy

import pytest
import torch
from mmengine.runner.checkpoint import load_state_dict as mmengine_load_state_dict

from _detector_factory import build_model, make_batch, small_model_cfg
from srcf_uav.models.frame_feature_cache import FrameFeatureCache


def _img(seed, shape=(3, 8, 12)):
    return torch.randn(shape, generator=torch.Generator().manual_seed(seed))


def test_get_put_equality_and_lru():
    cache = FrameFeatureCache(2)
    a, b, c = _img(0), _img(1), _img(2)
    cache.put(a, [a.sum(0, keepdim=True)])
    cache.put(b, [b.sum(0, keepdim=True)])
    assert torch.equal(cache.get(a.clone())[0], a.sum(0, keepdim=True))
    changed = a.clone()
    changed[0, 0, 0] += 1e-3                         # one pixel: another image
    assert cache.get(changed) is None
    cache.put(c, [c])                                # b is the least recently used now
    assert cache.get(b) is None and cache.get(a) is not None and cache.get(c) is not None
    assert len(cache) == 2
    assert (cache.hits, cache.misses) == (3, 2)
    with pytest.raises(ValueError, match='max_frames'):
        FrameFeatureCache(0)


def test_autocast_change_clears():
    cache = FrameFeatureCache(4)
    a = _img(0)
    cache.put(a, [a])
    with torch.autocast('cpu', dtype=torch.bfloat16):
        assert cache.get(a) is None and len(cache) == 0


def _count_encodes(model):
    calls = []
    enc = model._encode_images
    model._encode_images = lambda x: calls.append(x.shape[0]) or enc(x)
    return calls


def test_detector_encodes_a_shared_frame_once_and_predicts_the_same():
    """Sample 1 = frames (e, f, a, b) after sample 0 = (a, b, c, d), as consecutive test
    samples of a recording (key frames every second camera frame): with the cache only e
    and f are encoded for sample 1; the detections equal the uncached model's. train()
    empties the cache, training never uses it, loading weights (torch's or mmengine's
    loader) empties it."""
    cfg = small_model_cfg()
    cfg.frame_cache_size = 8
    model = build_model(cfg).eval()
    plain_cfg = copy.deepcopy(cfg)
    plain_cfg.frame_cache_size = 0
    plain = build_model(plain_cfg).eval()
    plain.load_state_dict(model.state_dict())
    assert plain.frame_cache is None

    inputs, samples = make_batch(seed=0, num_samples=2, empty_radar=())
    first = dict(imgs=inputs['imgs'][:1], points=inputs['points'][:1])
    imgs2 = torch.cat([inputs['imgs'][1:, :2], inputs['imgs'][:1, :2]], 1)   # e f a b
    second = dict(imgs=imgs2, points=inputs['points'][1:])
    calls = _count_encodes(model)
    with torch.no_grad():
        for batch, ds in ((first, samples[:1]), (second, samples[1:])):
            got = model.predict(batch, copy.deepcopy(ds))[0].pred_instances_3d
            want = plain.predict(batch, copy.deepcopy(ds))[0].pred_instances_3d
            assert torch.allclose(got.scores_3d, want.scores_3d, atol=1e-4)
            assert torch.allclose(got.bboxes_3d.tensor, want.bboxes_3d.tensor,
                                  atol=1e-4, rtol=1e-4)
    assert calls == [4, 2]
    assert model.frame_cache.hits == 2

    model.train()
    assert len(model.frame_cache) == 0
    model.loss(first, copy.deepcopy(samples[:1]))
    assert len(model.frame_cache) == 0 and calls[-2:] == [1, 3]   # key, history (no_grad)
    model.eval()
    with torch.no_grad():
        model.predict(first, copy.deepcopy(samples[:1]))
    assert len(model.frame_cache) == 4
    model.load_state_dict(plain.state_dict())
    assert len(model.frame_cache) == 0
    # mmengine's loader (load_checkpoint, the runner) bypasses nn.Module.load_state_dict
    with torch.no_grad():
        model.predict(first, copy.deepcopy(samples[:1]))
    assert len(model.frame_cache) == 4
    mmengine_load_state_dict(model, plain.state_dict())
    assert len(model.frame_cache) == 0


def test_repeated_frames_in_one_sample_are_encoded_once():
    """A padded sample (``pad_missing='repeat'``: the oldest frame repeated) encodes the
    repeated image once."""
    cfg = small_model_cfg()
    cfg.frame_cache_size = 8
    model = build_model(cfg).eval()
    inputs, samples = make_batch(seed=0, num_samples=1, empty_radar=())
    imgs = inputs['imgs'].clone()
    imgs[:, 2:] = imgs[:, 1:2]
    calls = _count_encodes(model)
    with torch.no_grad():
        model.predict(dict(imgs=imgs, points=inputs['points']), samples)
    assert calls == [2]
