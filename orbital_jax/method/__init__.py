"""The paper's method: perception (fig. 1), obstacle selection (Algorithm 1, Rule 1), the obstacle frame and
orbit (Algorithm 2, Rules 2 and 3), the control laws (eqs. 2-12), and the orbital-plus mechanisms."""
