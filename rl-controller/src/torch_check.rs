//! The smallest proof that libtorch is linked and computes: used by `rl-controller self-test`
//! and the smoke test.

use tch::Tensor;

/// Sum of `[[1,2],[3,4]] · I`, computed by libtorch: 10.
pub fn matmul_sum() -> f64 {
    let a = Tensor::from_slice(&[1.0f32, 2.0, 3.0, 4.0]).view([2, 2]);
    let eye = Tensor::eye(2, (tch::Kind::Float, tch::Device::Cpu));
    a.matmul(&eye).sum(tch::Kind::Double).double_value(&[])
}

#[cfg(test)]
mod tests {
    #[test]
    fn libtorch_loads_and_multiplies() {
        assert_eq!(super::matmul_sum(), 10.0);
        let t = tch::Tensor::from_slice(&[3.0f32, 4.0]);
        let norm = t.square().sum(tch::Kind::Float).sqrt().double_value(&[]);
        assert!((norm - 5.0).abs() < 1e-6);
    }
}
