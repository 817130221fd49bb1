//! `graph::check::check_op` passes for correct ops and catches a wrong
//! backward; it also covers the builtin ops one by one.

use uvo::graph::builtin::activation::Activation;
use uvo::graph::builtin::conv2d::Conv2d;
use uvo::graph::builtin::linear::Linear;
use uvo::graph::check::check_op;
use uvo::graph::{BackwardCtx, ForwardCtx, Op, Shape};
use uvo::gpu::{Dispatch, Gpu};
use uvo::ops::conv2d::Conv2dShape;
use uvo::ops::elementwise::{unary, Unary};
use uvo::reference;
use uvo::reference::finite_diff::rand_vec;

#[test]
fn builtin_ops_pass_the_check() {
    let gpu = Gpu::shared().unwrap();
    let (b, i, o) = (3, 6, 5);
    check_op(
        &gpu,
        Linear,
        &[(vec![b, i], rand_vec(b * i, 1)), (vec![o, i], rand_vec(o * i, 2)), (vec![o], rand_vec(o, 3))],
        |v| vec![reference::gemm::linear(b, i, o, &v[0], &v[1], &v[2])],
        1e-3,
    )
    .unwrap();
    check_op(&gpu, Activation::Sigmoid, &[(vec![4, 5], rand_vec(20, 4))], |v| vec![reference::elementwise::sigmoid(&v[0])], 1e-3).unwrap();
    let s = Conv2dShape { batch: 2, in_channels: 3, in_h: 5, in_w: 7, out_channels: 4, kernel_h: 3, kernel_w: 2, stride: 2, padding: 1 };
    check_op(
        &gpu,
        Conv2d { stride: 2, padding: 1, leaky: false },
        &[(vec![2, 3, 5, 7], rand_vec(s.input_len(), 5)), (vec![4, 3, 3, 2], rand_vec(s.weight_len(), 6)), (vec![4], rand_vec(4, 7))],
        |v| vec![reference::conv2d::forward(&s, &v[0], &v[1], &v[2], false)],
        1e-3,
    )
    .unwrap();
}

/// `2x` whose backward forgets the factor 2.
struct WrongDouble;

impl Op for WrongDouble {
    fn name(&self) -> &'static str {
        "wrong_double"
    }
    fn output_shapes(&self, inputs: &[Shape]) -> anyhow::Result<Vec<Shape>> {
        Ok(vec![inputs[0].clone()])
    }
    fn forward(&self, c: &ForwardCtx) -> anyhow::Result<Vec<Dispatch>> {
        Ok(vec![unary(c.gpu, Unary::Scale(2.0), c.inputs[0].numel(), c.inputs[0].buffer, c.outputs[0].buffer)?])
    }
    fn backward(&self, c: &BackwardCtx) -> anyhow::Result<Vec<Dispatch>> {
        let dx = c.grad_inputs[0].unwrap();
        Ok(vec![unary(c.gpu, Unary::Scale(1.0), dx.numel(), c.grad_outputs[0].buffer, dx.buffer)?])
    }
}

#[test]
fn a_wrong_backward_is_caught() {
    let gpu = Gpu::shared().unwrap();
    let err = check_op(&gpu, WrongDouble, &[(vec![7], rand_vec(7, 9))], |v| vec![v[0].iter().map(|x| 2.0 * x).collect()], 1e-3).unwrap_err();
    assert!(format!("{err:#}").contains("gradient of input 0"), "{err:#}");
}
