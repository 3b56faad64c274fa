//! Many runs in parallel (issue 5): work in progress.
