//! The conv2d kernels' WGSL variants, each assembled from the files its
//! first line names (`// requires: parts/... parts/...`, then the file
//! itself, as `tests/engine/shaders_validate.rs` assembles and checks them): a body
//! (`shaders/parts/conv2d_*_body.wgsl`), where the packed operands live
//! (storage buffers or textures, declared by the variant file) and how the
//! operand that is the same for the whole workgroup is loaded: the weight
//! quads of the forward and backward-data kernels
//! (`parts/conv2d_weights_lane.wgsl` or `_shared.wgsl`, subgroup
//! broadcasts), the output-gradient quads of the weight gradient
//! (`parts/conv2d_gradients_lane.wgsl` or `_shared.wgsl`, subgroup shuffles).

use super::conv2d_operands::Store;
pub use super::shader_variant::Variant;

const FWD: [Variant; 4] = [
    variant!(
        "conv2d_fwd",
        [
            "conv2d_fwd_body.wgsl",
            "conv2d_weights_lane.wgsl",
            "conv2d_blocks.wgsl"
        ]
    ),
    variant!(
        "conv2d_fwd_subgroup",
        [
            "conv2d_fwd_body.wgsl",
            "conv2d_weights_shared.wgsl",
            "conv2d_blocks.wgsl"
        ]
    ),
    variant!(
        "conv2d_fwd_textures",
        [
            "conv2d_fwd_body.wgsl",
            "conv2d_weights_lane.wgsl",
            "conv2d_texel.wgsl",
            "conv2d_blocks.wgsl"
        ]
    ),
    variant!(
        "conv2d_fwd_textures_subgroup",
        [
            "conv2d_fwd_body.wgsl",
            "conv2d_weights_shared.wgsl",
            "conv2d_texel.wgsl",
            "conv2d_blocks.wgsl"
        ]
    ),
];

const BWD_DATA: [Variant; 4] = [
    variant!(
        "conv2d_bwd_data",
        [
            "conv2d_bwd_data_body.wgsl",
            "conv2d_weights_lane.wgsl",
            "conv2d_blocks.wgsl"
        ]
    ),
    variant!(
        "conv2d_bwd_data_subgroup",
        [
            "conv2d_bwd_data_body.wgsl",
            "conv2d_weights_shared.wgsl",
            "conv2d_blocks.wgsl"
        ]
    ),
    variant!(
        "conv2d_bwd_data_textures",
        [
            "conv2d_bwd_data_body.wgsl",
            "conv2d_weights_lane.wgsl",
            "conv2d_texel.wgsl",
            "conv2d_blocks.wgsl"
        ]
    ),
    variant!(
        "conv2d_bwd_data_textures_subgroup",
        [
            "conv2d_bwd_data_body.wgsl",
            "conv2d_weights_shared.wgsl",
            "conv2d_texel.wgsl",
            "conv2d_blocks.wgsl"
        ]
    ),
];

const BWD_WEIGHT: [Variant; 4] = [
    variant!(
        "conv2d_bwd_weight",
        [
            "conv2d_bwd_weight_body.wgsl",
            "conv2d_gradients_lane.wgsl",
            "conv2d_blocks.wgsl"
        ]
    ),
    variant!(
        "conv2d_bwd_weight_subgroup",
        [
            "conv2d_bwd_weight_body.wgsl",
            "conv2d_gradients_shared.wgsl",
            "conv2d_blocks.wgsl"
        ]
    ),
    variant!(
        "conv2d_bwd_weight_textures",
        [
            "conv2d_bwd_weight_body.wgsl",
            "conv2d_gradients_lane.wgsl",
            "conv2d_texel.wgsl",
            "conv2d_blocks.wgsl"
        ]
    ),
    variant!(
        "conv2d_bwd_weight_textures_subgroup",
        [
            "conv2d_bwd_weight_body.wgsl",
            "conv2d_gradients_shared.wgsl",
            "conv2d_texel.wgsl",
            "conv2d_blocks.wgsl"
        ]
    ),
];

const PACK: [Variant; 2] = [
    variant!("conv2d_pack", ["conv2d_pack_body.wgsl"]),
    variant!(
        "conv2d_pack_textures",
        ["conv2d_pack_body.wgsl", "conv2d_texel.wgsl"]
    ),
];

fn index(store: Store, shared_weights: bool) -> usize {
    2 * (store == Store::Textures) as usize + shared_weights as usize
}

/// The forward kernel (entry `conv2d_fwd`).
pub fn forward(store: Store, shared_weights: bool) -> Variant {
    FWD[index(store, shared_weights)]
}

/// The backward-data kernel (entry `conv2d_bwd_data`).
pub fn backward_data(store: Store, shared_weights: bool) -> Variant {
    BWD_DATA[index(store, shared_weights)]
}

/// The backward-weight kernel (entry `conv2d_bwd_weight`).
pub fn backward_weight(store: Store, shared_gradients: bool) -> Variant {
    BWD_WEIGHT[index(store, shared_gradients)]
}

/// The packing kernels (entries `pack_activation`, `pack_weight`).
pub fn pack(store: Store) -> Variant {
    PACK[index(store, false) / 2]
}

/// Every variant, for the test that assembles each file as its first line says.
pub fn all() -> Vec<Variant> {
    FWD.iter()
        .chain(&BWD_DATA)
        .chain(&BWD_WEIGHT)
        .chain(&PACK)
        .copied()
        .collect()
}
