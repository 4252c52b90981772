//! The paper's models: GP force models, stochastic admittance dynamics, human arm, belief, disturbance cost.
