//! What the benchmarks share: the meshes they run on, the thread pool.
//!
//! Sizes: `BELTRAMI_BENCH_SIZES`, a comma-separated list of node counts out of
//! `1e4`, `1e5`, `1e6` (default `1e4,1e5`; the 10⁶-node cases take minutes).
//! Threads: `BELTRAMI_BENCH_THREADS` (default: one per core), the size of
//! rayon's global pool, which the solver's kernels and faer then use.

use std::collections::HashMap;
use std::fmt;
use std::sync::{Arc, Mutex, OnceLock};

use beltrami::solver::generate::GenerateSpec;
use beltrami::solver::surface::Builtin;
use beltrami::solver::{Mesh, Surface};

/// One benchmark mesh: structured quads on the table surface, or random
/// Delaunay triangles on the corkscrew, of about `nodes` nodes.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum Case {
    Quads { nodes: usize },
    Delaunay { nodes: usize },
}

impl Case {
    /// The generator spec `beltrami bench --generate` takes for this mesh.
    pub fn spec(self) -> String {
        match self {
            Case::Quads { nodes } => {
                let side = (nodes as f64).sqrt().round() as usize + 1;
                format!("structured:{side}x{side}")
            }
            Case::Delaunay { nodes } => format!("delaunay:{nodes}:1"),
        }
    }

    pub fn surface(self) -> Builtin {
        match self {
            Case::Quads { .. } => Builtin::Table,
            Case::Delaunay { .. } => Builtin::Corkscrew,
        }
    }

    /// The mesh, generated once per process and validated.
    pub fn mesh(self) -> Arc<Mesh> {
        static CACHE: OnceLock<Mutex<HashMap<Case, Arc<Mesh>>>> = OnceLock::new();
        let cache = CACHE.get_or_init(Default::default);
        if let Some(m) = cache.lock().unwrap().get(&self) {
            return m.clone();
        }
        let domain = self.surface().domain();
        let mut mesh = GenerateSpec::parse(&self.spec())
            .and_then(|s| s.generate(&domain))
            .expect("a benchmark mesh");
        mesh.validate(&domain).expect("a valid benchmark mesh");
        let mesh = Arc::new(mesh);
        cache.lock().unwrap().insert(self, mesh.clone());
        mesh
    }
}

impl fmt::Display for Case {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let (kind, n) = match *self {
            Case::Quads { nodes } => ("table-quads", nodes),
            Case::Delaunay { nodes } => ("corkscrew-delaunay", nodes),
        };
        write!(f, "{kind}-1e{}", (n as f64).log10().round())
    }
}

/// The cases of the sizes `BELTRAMI_BENCH_SIZES` selects, quads first.
pub fn cases() -> Vec<Case> {
    let sizes = std::env::var("BELTRAMI_BENCH_SIZES").unwrap_or_else(|_| "1e4,1e5".into());
    let nodes: Vec<usize> = sizes
        .split(',')
        .map(|s| match s.trim() {
            "1e4" => 10_000,
            "1e5" => 100_000,
            "1e6" => 1_000_000,
            other => panic!("BELTRAMI_BENCH_SIZES: `{other}` is not 1e4, 1e5 or 1e6"),
        })
        .collect();
    let quads = nodes.iter().map(|&nodes| Case::Quads { nodes });
    let delaunay = nodes.iter().map(|&nodes| Case::Delaunay { nodes });
    quads.chain(delaunay).collect()
}

/// Sizes rayon's global pool; returns the thread count.
pub fn init_threads() -> usize {
    let threads = std::env::var("BELTRAMI_BENCH_THREADS")
        .ok()
        .and_then(|s| s.parse().ok())
        .filter(|&n| n > 0)
        .unwrap_or_else(|| std::thread::available_parallelism().map_or(1, |n| n.get()));
    rayon::ThreadPoolBuilder::new()
        .num_threads(threads)
        .build_global()
        .expect("rayon's global pool is not built yet");
    threads
}

/// The surface of a case, as the solver takes it.
pub fn surface(case: &Case) -> &'static dyn Surface {
    match case.surface() {
        Builtin::Table => &Builtin::Table,
        Builtin::Corkscrew => &Builtin::Corkscrew,
        other => unreachable!("no benchmark on {other:?}"),
    }
}
