//! Encoding and decoding meshes: JSON (`api/schemas/mesh.schema.json`) and
//! binary glTF (`.glb`), on the meshes of `benches/solver.rs`.
//!
//! `cargo bench --bench formats`; sizes: see `common/mod.rs`.

mod common;

use beltrami::formats::{gltf, json};
use common::{Case, cases, surface};
use divan::{Bencher, black_box};

fn main() {
    common::init_threads();
    divan::main();
}

#[divan::bench(args = cases(), sample_count = 20, max_time = 10)]
fn json_encode(bencher: Bencher, case: &Case) {
    let mesh = case.mesh();
    let surface = surface(case);
    bencher
        .counter(divan::counter::BytesCount::of_slice(&json::encode(
            &mesh, surface,
        )))
        .bench_local(|| json::encode(black_box(&mesh), surface));
}

#[divan::bench(args = cases(), sample_count = 20, max_time = 10)]
fn json_decode(bencher: Bencher, case: &Case) {
    let bytes = json::encode(&case.mesh(), surface(case));
    bencher
        .counter(divan::counter::BytesCount::of_slice(&bytes))
        .bench_local(|| json::decode(black_box(&bytes)).unwrap());
}

#[divan::bench(args = cases(), sample_count = 20, max_time = 10)]
fn glb_encode(bencher: Bencher, case: &Case) {
    let mesh = case.mesh();
    let surface = surface(case);
    bencher
        .counter(divan::counter::BytesCount::of_slice(
            &gltf::encode_glb(&mesh, surface, None).unwrap(),
        ))
        .bench_local(|| gltf::encode_glb(black_box(&mesh), surface, None).unwrap());
}

#[divan::bench(args = cases(), sample_count = 20, max_time = 10)]
fn glb_decode(bencher: Bencher, case: &Case) {
    let surface = surface(case);
    let bytes = gltf::encode_glb(&case.mesh(), surface, None).unwrap();
    let limits = gltf::GltfLimits::default();
    bencher
        .counter(divan::counter::BytesCount::of_slice(&bytes))
        .bench_local(|| {
            gltf::decode(
                black_box(&bytes),
                gltf::UvSource::Texcoord,
                surface,
                &limits,
            )
            .unwrap()
        });
}
