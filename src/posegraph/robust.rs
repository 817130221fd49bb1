//! Robust kernels on the squared Mahalanobis norm `s = e^T Lambda e` of an
//! edge; an edge costs `rho(s) / 2`, and the normal equations weigh it by
//! `rho'(s)` (iteratively reweighted least squares).

/// The default width: `sqrt` of the 95% quantile of a chi-square with 6
/// degrees of freedom, so an inlier edge of a 6-DoF pose is (almost) quadratic.
pub const DEFAULT_WIDTH: f64 = 3.5485;

#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
pub enum RobustKind {
    None,
    Huber,
    Cauchy,
}

#[derive(Clone, Copy, Debug, PartialEq)]
pub struct RobustKernel {
    pub kind: RobustKind,
    /// In units of the Mahalanobis norm `sqrt(s)`.
    pub width: f64,
}

impl Default for RobustKernel {
    fn default() -> Self {
        Self {
            kind: RobustKind::None,
            width: DEFAULT_WIDTH,
        }
    }
}

impl RobustKernel {
    pub fn new(kind: RobustKind, width: f64) -> Self {
        Self { kind, width }
    }

    /// `rho(s)`.
    pub fn rho(&self, s: f64) -> f64 {
        let k2 = self.width * self.width;
        match self.kind {
            RobustKind::None => s,
            RobustKind::Huber => {
                if s <= k2 {
                    s
                } else {
                    2.0 * self.width * s.sqrt() - k2
                }
            }
            RobustKind::Cauchy => k2 * (s / k2).ln_1p(),
        }
    }

    /// `rho'(s)`, the weight of the edge in the normal equations.
    pub fn weight(&self, s: f64) -> f64 {
        let k2 = self.width * self.width;
        match self.kind {
            RobustKind::None => 1.0,
            RobustKind::Huber => {
                if s <= k2 {
                    1.0
                } else {
                    self.width / s.sqrt()
                }
            }
            RobustKind::Cauchy => 1.0 / (1.0 + s / k2),
        }
    }
}
