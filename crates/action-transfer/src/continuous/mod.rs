//! Continuous state spaces (SPEC section 7): the paper's extension of RTP.
