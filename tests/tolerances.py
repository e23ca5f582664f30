"""Tolerances shared by the test suite (one place, DESIGN.md section 7)."""

#: relative tolerance of central finite differences (step ~1e-6 on O(1) quantities)
FD_RTOL = 1e-5
#: absolute floor added to FD comparisons
FD_ATOL = 1e-6
#: closed form vs OSQP (relative to max(1, |u|))
AGREE_TOL = 1e-6
#: two exact closed forms of the same QP
EXACT_TOL = 1e-9
#: slack when checking an inequality that holds exactly (relative to the magnitude of its terms)
CERT_RTOL = 1e-9
