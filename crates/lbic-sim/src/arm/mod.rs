//! The PAM arm simulator (rigid-body chain, muscles, friction, sensors).
