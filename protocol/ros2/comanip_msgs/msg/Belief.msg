# Belief over the human's discrete goals (modes), eq. 12 corrected.
std_msgs/Header header
string[] modes
# Posterior probability of each mode; they sum to 1.
float64[] probabilities
# Log-likelihood of the latest force sample under each mode.
float64[] log_likelihoods
# False when the force was below the gate and the belief was carried over unchanged.
bool updated
