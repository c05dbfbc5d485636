//! One application of the hierarchy: the symmetric V(1,1) cycle that
//! preconditions CG, and the nested-iteration (F-cycle) start of a run's
//! first solve.

use rayon::prelude::*;

use super::super::super::sparse::{CHUNK, Csr, add_into};
use super::super::cholesky::Cholesky;
use super::super::pcg::Preconditioner;
use super::smoother::{CHEBYSHEV_DEGREE, Smoother, post_smooth, pre_smooth};
use super::{Hierarchy, Level};

/// Work vectors of one level l above the coarsest: the smoothed iterate, the
/// residual and the Chebyshev direction (empty at degree 1, which needs none)
/// on level l, and the right-hand side and correction of level l + 1.
#[derive(Default)]
struct Work {
    x: Vec<f64>,
    r: Vec<f64>,
    d: Vec<f64>,
    coarse_b: Vec<f64>,
    coarse_x: Vec<f64>,
}

/// The vectors of [`Hierarchy::nested_start`] on each level below the
/// finest: the restricted residual (then the V-cycle's correction), the
/// correction so far and its residual. Sized on first use, so runs that
/// never take the nested start never hold them (at 10⁶ unknowns on the
/// table they are 3 × 0.125 × 10⁶ numbers).
#[derive(Default)]
struct NestedWork {
    rhs: Vec<Vec<f64>>,
    e: Vec<Vec<f64>>,
    res: Vec<Vec<f64>>,
}

impl NestedWork {
    fn fit(&mut self, coarse_sizes: &[usize]) {
        for v in [&mut self.rhs, &mut self.e, &mut self.res] {
            v.resize_with(coarse_sizes.len(), Vec::new);
            for (x, &n) in v.iter_mut().zip(coarse_sizes) {
                x.resize(n, 0.0);
            }
        }
    }
}

/// The work vectors of a hierarchy's cycles: those of each level above the
/// coarsest, and those of the nested start. Their contents do not outlive
/// a solve, so one set serves every system of a run in turn.
#[derive(Default)]
pub(crate) struct CycleWork {
    levels: Vec<Work>,
    nested: NestedWork,
}

impl CycleWork {
    /// Sizes the vectors for a hierarchy with `sizes` unknowns per level
    /// (finest first); capacity only grows.
    fn fit(&mut self, sizes: &[usize]) {
        self.levels.resize_with(sizes.len() - 1, Work::default);
        for (w, pair) in self.levels.iter_mut().zip(sizes.windows(2)) {
            let (n, nc) = (pair[0], pair[1]);
            w.x.resize(n, 0.0);
            w.r.resize(n, 0.0);
            w.d.resize(if CHEBYSHEV_DEGREE > 1 { n } else { 0 }, 0.0);
            w.coarse_b.resize(nc, 0.0);
            w.coarse_x.resize(nc, 0.0);
        }
    }
}

/// A hierarchy with the work vectors of its levels: CG's preconditioner.
pub(crate) struct VCycle<'a> {
    hierarchy: &'a mut Hierarchy,
    work: &'a mut CycleWork,
}

impl<'a> VCycle<'a> {
    /// `hierarchy`'s cycles in `work`, sized for it.
    pub(crate) fn new(hierarchy: &'a mut Hierarchy, work: &'a mut CycleWork) -> Self {
        work.fit(&hierarchy.sizes());
        VCycle { hierarchy, work }
    }
}

impl Preconditioner for VCycle<'_> {
    fn apply(&mut self, a: &Csr, r: &[f64], z: &mut [f64]) {
        self.hierarchy.apply(a, &mut self.work.levels, r, z);
    }

    fn nested_start(&mut self, a: &Csr, r: &[f64], e: &mut [f64]) {
        let CycleWork { levels, nested } = &mut *self.work;
        self.hierarchy.nested_start(a, (levels, nested), r, e);
    }
}

impl Hierarchy {
    /// z = B r, one V-cycle from zero, with `a` the finest operator and
    /// `work` sized by [`CycleWork::fit`] for this hierarchy.
    fn apply(&mut self, a: &Csr, work: &mut [Work], r: &[f64], z: &mut [f64]) {
        cycle(
            0,
            a,
            &self.levels,
            &self.smoothers,
            &mut self.coarse,
            r,
            z,
            work,
        );
    }

    /// e ≈ A⁻¹ r by nested iteration: r restricted to every coarser level,
    /// one full-multigrid cycle (F-cycle; Trottenberg, Oosterlee & Schüller,
    /// *Multigrid*, 2001, § 2.6) on the levels below the finest (the
    /// coarsest solved, then on each level upwards the coarser correction
    /// interpolated and improved by one V-cycle), and its correction on the
    /// first coarse level interpolated to the finest. The finest level's
    /// own V-cycle is left to CG, whose first iteration runs one: the
    /// smooth part of the error, which a V-cycle from zero leaves to one
    /// pass of the coarse levels, is solved level by level. `a` is the
    /// finest operator (read by no level below it); `work` as for
    /// [`Hierarchy::apply`]. Without coarse levels, the coarsest solve.
    fn nested_start(
        &mut self,
        a: &Csr,
        (work, nw): (&mut [Work], &mut NestedWork),
        r: &[f64],
        e: &mut [f64],
    ) {
        let depth = self.levels.len();
        if depth == 0 {
            e.copy_from_slice(r);
            self.coarse.precondition_in_place(e, 1);
            return;
        }
        let sizes = self.sizes();
        nw.fit(&sizes[1..]);
        // nw.*[k − 1] belongs to level k
        self.levels[0].r.spmv(r, &mut nw.rhs[0]);
        for k in 1..depth {
            let (done, rest) = nw.rhs.split_at_mut(k);
            self.levels[k].r.spmv(&done[k - 1], &mut rest[0]);
        }
        let coarsest = &mut nw.e[depth - 1];
        coarsest.copy_from_slice(&nw.rhs[depth - 1]);
        self.coarse.precondition_in_place(coarsest, 1);
        // each coarse level k upwards: e_k = P e_(k+1), e_k += V(rhs_k − A_k e_k)
        for k in (1..depth).rev() {
            let (above, below) = nw.e.split_at_mut(k);
            let e_k = &mut above[k - 1];
            self.levels[k].p.spmv(&below[0], e_k);
            let (rhs_k, res_k) = (&mut nw.rhs[k - 1], &mut nw.res[k - 1]);
            self.levels[k - 1].coarse.residual(rhs_k, e_k, res_k);
            // rhs_k is read no more: the V-cycle's correction goes there
            cycle(
                k,
                a,
                &self.levels,
                &self.smoothers,
                &mut self.coarse,
                res_k,
                rhs_k,
                &mut work[k..],
            );
            add_into(e_k, rhs_k);
        }
        self.levels[0].p.spmv(&nw.e[0], e);
    }
}

/// The V-cycle from level `l` down, for the right-hand side `b` of level l
/// into `out`. `work` holds the work sets of levels l, l + 1, …: level
/// l + 1's right-hand side and correction are in `work[0]`, so each level
/// reads and writes its own vectors and its caller's only.
#[allow(clippy::too_many_arguments)]
fn cycle(
    l: usize,
    a_fine: &Csr,
    levels: &[Level],
    smoothers: &[Smoother],
    coarse: &mut Cholesky,
    b: &[f64],
    out: &mut [f64],
    work: &mut [Work],
) {
    if l == levels.len() {
        out.copy_from_slice(b);
        coarse.precondition_in_place(out, 1);
        return;
    }
    let a = if l == 0 {
        a_fine
    } else {
        &levels[l - 1].coarse
    };
    let (w, below) = work
        .split_first_mut()
        .expect("a work set per level above the coarsest");
    pre_smooth(a, &smoothers[l], b, &mut w.x, &mut w.d);
    a.residual(b, &w.x, &mut w.r);
    levels[l].r.spmv(&w.r, &mut w.coarse_b);
    cycle(
        l + 1,
        a_fine,
        levels,
        smoothers,
        coarse,
        &w.coarse_b,
        &mut w.coarse_x,
        below,
    );
    // x += P x_c
    let (p, xc) = (&levels[l].p, &w.coarse_x);
    w.x.par_chunks_mut(CHUNK).enumerate().for_each(|(c, xs)| {
        for (k, xi) in xs.iter_mut().enumerate() {
            *xi += p.row_dot(c * CHUNK + k, xc);
        }
    });
    post_smooth(a, &smoothers[l], b, &mut w.x, &mut w.d, out);
}
