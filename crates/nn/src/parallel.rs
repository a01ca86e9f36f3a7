//! Data parallelism for a training step: the batch is split into row blocks, each block's
//! forward and backward runs on its own replica of the network (one per thread), and the
//! replicas' gradients are summed into the master network in a fixed order.
//!
//! For networks of the paper's size this scales better than splitting each matrix product
//! across threads: one synchronization per step instead of one per product. The result is
//! deterministic for a given thread count (the gradient sum's order is fixed), but differs
//! in the last bits between thread counts because the batch sum is split differently.

use super::param::Parameters;
use super::scalar::Scalar;
use std::marker::PhantomData;

/// A master network and its per-thread replicas.
#[derive(Debug, Clone)]
pub struct DataParallel<T, N> {
    /// The network the optimizer updates.
    pub master: N,
    replicas: Vec<N>,
    scalar: PhantomData<T>,
}

impl<T: Scalar, N: Parameters<T> + Clone + Send + Sync> DataParallel<T, N> {
    /// `n_workers` workers (1 means no parallelism: the master does the work itself).
    pub fn new(master: N, n_workers: usize) -> Self {
        let replicas = if n_workers > 1 {
            vec![master.clone(); n_workers]
        } else {
            Vec::new()
        };
        DataParallel {
            master,
            replicas,
            scalar: PhantomData,
        }
    }

    /// Number of workers.
    pub fn n_workers(&self) -> usize {
        self.replicas.len().max(1)
    }

    /// Run `work(net, workspace)` for every worker in parallel, worker `i` with
    /// `workspaces[i]` (its share of the batch and its buffers) and a replica holding the
    /// master's current weights and zeroed gradients; then set the master's gradients to
    /// the sum of the workers' (worker 0 first). `work` runs the forward, loss and backward
    /// of its share and returns what it likes (e.g. its loss).
    ///
    /// # Panics
    /// If `workspaces.len()` differs from [`DataParallel::n_workers`].
    pub fn gradients<S: Send, R: Send>(
        &mut self,
        workspaces: &mut [S],
        work: impl Fn(&mut N, &mut S) -> R + Sync,
    ) -> Vec<R> {
        assert_eq!(
            workspaces.len(),
            self.n_workers(),
            "one workspace per worker"
        );
        if self.replicas.is_empty() {
            self.master.zero_grad();
            return vec![work(&mut self.master, &mut workspaces[0])];
        }
        let master = &self.master;
        let mut out: Vec<Option<R>> = (0..self.replicas.len()).map(|_| None).collect();
        rayon::scope(|scope| {
            for ((replica, slot), ws) in self
                .replicas
                .iter_mut()
                .zip(out.iter_mut())
                .zip(workspaces.iter_mut())
            {
                let work = &work;
                scope.spawn(move |_| {
                    for (dst, src) in replica.groups_mut().into_iter().zip(master.param_buffers()) {
                        dst.params.copy_from_slice(src);
                        dst.grads.fill(T::zero());
                    }
                    *slot = Some(work(replica, ws));
                });
            }
        });
        for (gi, dst) in self.master.groups_mut().into_iter().enumerate() {
            for (ri, replica) in self.replicas.iter_mut().enumerate() {
                let groups = replica.groups_mut();
                let src = &groups[gi].grads;
                if ri == 0 {
                    dst.grads.copy_from_slice(src);
                } else {
                    for (g, x) in dst.grads.iter_mut().zip(src.iter()) {
                        *g = *g + *x;
                    }
                }
            }
        }
        out.into_iter()
            .map(|r| r.expect("every worker ran"))
            .collect()
    }
}

/// Split `n` items into `parts` contiguous blocks as equal as possible.
pub fn split_even(n: usize, parts: usize) -> Vec<std::ops::Range<usize>> {
    let parts = parts.max(1);
    (0..parts)
        .map(|i| (i * n / parts)..((i + 1) * n / parts))
        .collect()
}
