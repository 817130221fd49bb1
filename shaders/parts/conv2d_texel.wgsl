// A packed operand in a 2-D rgba32float texture: quad i at column
// i mod 2^ROW_SHIFT of row i >> ROW_SHIFT (ops::conv2d_operands::ROW_TEXELS
// texels a row; ops::conv2d_kernels sets ROW_SHIFT).
override ROW_SHIFT: u32;

fn texel(i: u32) -> vec2<u32> {
    return vec2<u32>(i & ((1u << ROW_SHIFT) - 1u), i >> ROW_SHIFT);
}
