"""SRCF-UAV model modules; importing registers them with mmdet3d's registries
(``MODELS`` / ``TASK_UTILS``). One import per module of this package."""
from . import box_coding, ray_utils  # noqa: F401  (helpers, no registered classes)
from .adaptive_mixing import AdaptiveMixing
from .dva_fusion import DVAFusion
from .hungarian_assigner import UAVHungarianAssigner3D
from .nms_free_coder import NMSFreeBBoxCoder
from .proposal_head import UAVProposalHead
from .query_init import RadarImageQueryInit
from .radar_encoder import RadarFeatures, RadarMLPEncoder
from .radar_fusion_baselines import RadarCrossAttentionFusion, RARFusion
from .radar_self_attention import RadarSelfAttention
from .scale_adaptive_attention import ScaleAdaptiveSelfAttention
from .spatial_temporal_sampling import SpatialTemporalSampling
from .srcf_uav import SRCFUAV
from .srcf_uav_decoder import SRCFUAVDecoder, SRCFUAVDecoderLayer
from .srcf_uav_head import SRCFUAVHead

__all__ = [
    'AdaptiveMixing', 'DVAFusion', 'UAVHungarianAssigner3D', 'NMSFreeBBoxCoder',
    'UAVProposalHead', 'RadarImageQueryInit', 'RadarFeatures', 'RadarMLPEncoder',
    'RadarCrossAttentionFusion', 'RARFusion', 'RadarSelfAttention',
    'ScaleAdaptiveSelfAttention', 'SpatialTemporalSampling', 'SRCFUAV', 'SRCFUAVDecoder',
    'SRCFUAVDecoderLayer', 'SRCFUAVHead', 'box_coding', 'ray_utils',
]
