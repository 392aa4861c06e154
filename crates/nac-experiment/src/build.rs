//! The built-in environments, policies and bases behind one type each, so that one
//! monomorphized learner serves every combination a config can name.

use nac_env::{CartPoleLinear, CartPoleNonlinear, DiscreteMdp, Environment, Lqr, Step};
use nac_linalg::Matrix;
use nac_policy::{
    Basis, ConstantBasis, EpsilonSoft, FourierBasis, GaussianRbfBasis, GibbsLinear, GibbsTabular,
    LinearGaussian, OneHotActionFeatures, OneHotBasis, Policy, PolicyError, PolynomialBasis, QuadraticBasis,
};
use rand::Rng;

/// Any built-in environment.
#[derive(Debug, Clone)]
pub enum AnyEnv {
    /// A general LQR.
    Lqr(Lqr),
    /// The linear cart-pole.
    CartLinear(CartPoleLinear),
    /// The nonlinear cart-pole.
    CartNonlinear(CartPoleNonlinear),
    /// A tabular MDP.
    Discrete(DiscreteMdp),
}

macro_rules! each_env {
    ($self:expr, $e:ident => $body:expr) => {
        match $self {
            AnyEnv::Lqr($e) => $body,
            AnyEnv::CartLinear($e) => $body,
            AnyEnv::CartNonlinear($e) => $body,
            AnyEnv::Discrete($e) => $body,
        }
    };
}

impl Environment for AnyEnv {
    fn state_dim(&self) -> usize {
        each_env!(self, e => e.state_dim())
    }
    fn action_dim(&self) -> usize {
        each_env!(self, e => e.action_dim())
    }
    fn discount(&self) -> f64 {
        each_env!(self, e => e.discount())
    }
    fn reset<R: Rng + ?Sized>(&self, rng: &mut R, x: &mut [f64]) {
        each_env!(self, e => e.reset(rng, x))
    }
    fn step<R: Rng + ?Sized>(&self, x: &[f64], u: &[f64], rng: &mut R, x_next: &mut [f64]) -> Step {
        each_env!(self, e => e.step(x, u, rng, x_next))
    }
    fn discrete_sizes(&self) -> Option<(usize, usize)> {
        each_env!(self, e => e.discrete_sizes())
    }
    fn gain_radius(&self, gain: &[f64]) -> Option<f64> {
        each_env!(self, e => e.gain_radius(gain))
    }
    fn state_scale(&self) -> Option<f64> {
        each_env!(self, e => e.state_scale())
    }
}

impl AnyEnv {
    /// The LQR whose oracle is exact for this environment, if any.
    pub fn lqr(&self) -> Option<&Lqr> {
        match self {
            AnyEnv::Lqr(l) => Some(l),
            AnyEnv::CartLinear(c) => Some(c.lqr()),
            _ => None,
        }
    }

    /// The tabular MDP, if this is one.
    pub fn mdp(&self) -> Option<&DiscreteMdp> {
        match self {
            AnyEnv::Discrete(m) => Some(m),
            _ => None,
        }
    }
}

/// Any built-in policy.
#[derive(Debug, Clone)]
pub enum AnyPolicy {
    /// `u ~ N(Kx, diag σ²)`.
    Gaussian(LinearGaussian),
    /// Softmax table.
    Gibbs(GibbsTabular),
    /// Softmax over linear state–action features (boxed: it carries its basis).
    GibbsLinear(Box<GibbsLinear<OneHotActionFeatures<AnyBasis>>>),
    /// Boltzmann over a Q-table.
    Soft(EpsilonSoft),
}

macro_rules! each_policy {
    ($self:expr, $p:ident => $body:expr) => {
        match $self {
            AnyPolicy::Gaussian($p) => $body,
            AnyPolicy::Gibbs($p) => $body,
            AnyPolicy::GibbsLinear($p) => $body,
            AnyPolicy::Soft($p) => $body,
        }
    };
}

impl Policy for AnyPolicy {
    fn state_dim(&self) -> usize {
        each_policy!(self, p => p.state_dim())
    }
    fn action_dim(&self) -> usize {
        each_policy!(self, p => p.action_dim())
    }
    fn num_params(&self) -> usize {
        each_policy!(self, p => p.num_params())
    }
    fn params(&self) -> &[f64] {
        each_policy!(self, p => p.params())
    }
    fn set_params(&mut self, theta: &[f64]) -> Result<(), PolicyError> {
        each_policy!(self, p => p.set_params(theta))
    }
    fn sample<R: Rng + ?Sized>(&self, x: &[f64], rng: &mut R, u: &mut [f64]) {
        each_policy!(self, p => p.sample(x, rng, u))
    }
    fn log_prob(&self, x: &[f64], u: &[f64]) -> f64 {
        each_policy!(self, p => p.log_prob(x, u))
    }
    fn score(&self, x: &[f64], u: &[f64], psi: &mut [f64]) {
        each_policy!(self, p => p.score(x, u, psi))
    }
    fn num_advantage_residuals(&self) -> usize {
        each_policy!(self, p => p.num_advantage_residuals())
    }
    fn advantage_residuals(&self, x: &[f64], u: &[f64], out: &mut [f64]) {
        each_policy!(self, p => p.advantage_residuals(x, u, out))
    }
    fn all_action_fisher(&self, x: &[f64], out: &mut [f64]) {
        each_policy!(self, p => p.all_action_fisher(x, out))
    }
    fn project_params(&self, theta: &mut [f64]) -> bool {
        each_policy!(self, p => p.project_params(theta))
    }
    fn discrete_sizes(&self) -> Option<(Option<usize>, usize)> {
        each_policy!(self, p => p.discrete_sizes())
    }
    fn linear_gain(&self) -> Option<&[f64]> {
        each_policy!(self, p => p.linear_gain())
    }
}

/// Any built-in basis.
#[derive(Debug, Clone)]
pub enum AnyBasis {
    /// `φ = 1`.
    Constant(ConstantBasis),
    /// Quadratic monomials.
    Quadratic(QuadraticBasis),
    /// One-hot state index.
    OneHot(OneHotBasis),
    /// Polynomial monomials.
    Polynomial(PolynomialBasis),
    /// Gaussian RBFs.
    Rbf(GaussianRbfBasis),
    /// Fourier cosines.
    Fourier(FourierBasis),
}

macro_rules! each_basis {
    ($self:expr, $b:ident => $body:expr) => {
        match $self {
            AnyBasis::Constant($b) => $body,
            AnyBasis::Quadratic($b) => $body,
            AnyBasis::OneHot($b) => $body,
            AnyBasis::Polynomial($b) => $body,
            AnyBasis::Rbf($b) => $body,
            AnyBasis::Fourier($b) => $body,
        }
    };
}

impl Basis for AnyBasis {
    fn input_dim(&self) -> usize {
        each_basis!(self, b => b.input_dim())
    }
    fn dim(&self) -> usize {
        each_basis!(self, b => b.dim())
    }
    fn eval(&self, x: &[f64], out: &mut [f64]) {
        each_basis!(self, b => b.eval(x, out))
    }
}

/// The exact answers available for an environment.
#[derive(Debug, Clone)]
pub enum Oracle {
    /// The LQR oracle (linear-Gaussian policies).
    Lqr(Lqr),
    /// The discrete oracle (tabular policies).
    Discrete(DiscreteMdp),
    /// No oracle (the nonlinear cart-pole).
    None,
}

impl Oracle {
    /// The oracle of `env`.
    pub fn of(env: &AnyEnv) -> Self {
        match (env.lqr(), env.mdp()) {
            (Some(l), _) => Oracle::Lqr(l.clone()),
            (_, Some(m)) => Oracle::Discrete(m.clone()),
            _ => Oracle::None,
        }
    }

    /// The exact unnormalized `J` of `policy` (`−∞` for an unstable LQR gain), or `None`
    /// when no oracle applies or the oracle refuses (e.g. an overflow).
    pub fn j(&self, policy: &AnyPolicy) -> Option<f64> {
        match (self, policy) {
            (Oracle::Lqr(_), AnyPolicy::Gaussian(p)) => {
                let mut sigma = vec![0.0; p.action_dim()];
                p.sigmas(&mut sigma);
                self.j_gain(p.gain(), &sigma)
            }
            // `None` for a policy that does not fit the table
            (Oracle::Discrete(_), _) => self.j_tabular(policy),
            _ => None,
        }
    }

    /// The exact `J` of a policy over the discrete oracle's states and actions.
    pub fn j_tabular<P: Policy>(&self, policy: &P) -> Option<f64> {
        let Oracle::Discrete(mdp) = self else { return None };
        let table = nac_algo::tabular_natural::policy_table(policy, mdp.n_states(), mdp.n_actions()).ok()?;
        mdp.evaluate(&table).ok().map(|e| e.j)
    }

    /// The exact `J` of the LQR policy with gain `gain` (row-major) and `sigma` (σ may be 0).
    pub fn j_gain(&self, gain: &[f64], sigma: &[f64]) -> Option<f64> {
        let Oracle::Lqr(lqr) = self else { return None };
        let k = Matrix::from_row_major(lqr.m(), lqr.n(), gain.to_vec()).ok()?;
        lqr.expected_return(&k, sigma).ok()
    }

    /// `J*`, when the oracle has one.
    pub fn j_star(&self) -> Option<f64> {
        match self {
            Oracle::Lqr(l) => l.optimal().ok().map(|o| o.j),
            Oracle::Discrete(m) => m.optimal().ok().map(|o| o.j),
            Oracle::None => None,
        }
    }
}
