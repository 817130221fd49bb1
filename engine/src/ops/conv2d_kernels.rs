//! The conv2d kernels' WGSL variants, each assembled from the files its
//! first line names (`// requires: parts/... parts/...`, then the file
//! itself; `crate::shaders`): a body
//! (`shaders/parts/conv2d_*_body.wgsl`), where the packed operands live
//! (storage buffers or textures, declared by the variant file) and how the
//! operand that is the same for the whole workgroup is loaded: the weight
//! quads of the forward and backward-data kernels
//! (`parts/conv2d_weights_lane.wgsl` or `_shared.wgsl`, subgroup
//! broadcasts), the output-gradient quads of the weight gradient
//! (`parts/conv2d_gradients_lane.wgsl` or `_shared.wgsl`, subgroup shuffles).

use super::conv2d_operands::Store;
use crate::shaders::{self, Source};

const FWD: [Source; 4] = [
    shaders::CONV2D_FWD,
    shaders::CONV2D_FWD_SUBGROUP,
    shaders::CONV2D_FWD_TEXTURES,
    shaders::CONV2D_FWD_TEXTURES_SUBGROUP,
];

const BWD_DATA: [Source; 4] = [
    shaders::CONV2D_BWD_DATA,
    shaders::CONV2D_BWD_DATA_SUBGROUP,
    shaders::CONV2D_BWD_DATA_TEXTURES,
    shaders::CONV2D_BWD_DATA_TEXTURES_SUBGROUP,
];

const BWD_WEIGHT: [Source; 4] = [
    shaders::CONV2D_BWD_WEIGHT,
    shaders::CONV2D_BWD_WEIGHT_SUBGROUP,
    shaders::CONV2D_BWD_WEIGHT_TEXTURES,
    shaders::CONV2D_BWD_WEIGHT_TEXTURES_SUBGROUP,
];

const PACK: [Source; 2] = [shaders::CONV2D_PACK, shaders::CONV2D_PACK_TEXTURES];

fn index(store: Store, shared_weights: bool) -> usize {
    2 * (store == Store::Textures) as usize + shared_weights as usize
}

/// The forward kernel (entry `conv2d_fwd`).
pub fn forward(store: Store, shared_weights: bool) -> Source {
    FWD[index(store, shared_weights)]
}

/// The backward-data kernel (entry `conv2d_bwd_data`).
pub fn backward_data(store: Store, shared_weights: bool) -> Source {
    BWD_DATA[index(store, shared_weights)]
}

/// The backward-weight kernel (entry `conv2d_bwd_weight`).
pub fn backward_weight(store: Store, shared_gradients: bool) -> Source {
    BWD_WEIGHT[index(store, shared_gradients)]
}

/// The packing kernels (entries `pack_activation`, `pack_weight`).
pub fn pack(store: Store) -> Source {
    PACK[index(store, false) / 2]
}
