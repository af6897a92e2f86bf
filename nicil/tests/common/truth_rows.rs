//! The converged (`quad`) rows of a truth table (`data/reference/truth/<name>_truth.csv`): inputs and
//! η, for the table-mode test and the `table_accuracy` example (`#[path]`-included by both).

pub struct Row {
    pub rho: f64,
    pub t: f64,
    pub b: f64,
    pub eta: [f64; 3],
}

pub fn read(name: &str) -> Vec<Row> {
    let path = format!(
        "{}/../data/reference/truth/{name}_truth.csv",
        env!("CARGO_MANIFEST_DIR")
    );
    let mut rdr = csv::Reader::from_path(&path).unwrap_or_else(|e| panic!("{path}: {e}"));
    let head: Vec<String> = rdr.headers().unwrap().iter().map(String::from).collect();
    let col = |n: &str| head.iter().position(|h| h == n).unwrap();
    let (ir, it, ib, io, ih, ia, is) = (
        col("rho_cgs"),
        col("T_K"),
        col("B_G"),
        col("eta_ohm"),
        col("eta_hall"),
        col("eta_ambi"),
        col("truth_source"),
    );
    rdr.records()
        .map(|r| r.unwrap())
        .filter(|r| r[is].trim() == "quad")
        .map(|r| {
            let v = |i: usize| r[i].trim().parse::<f64>().unwrap();
            Row {
                rho: v(ir),
                t: v(it),
                b: v(ib),
                eta: [v(io), v(ih), v(ia)],
            }
        })
        .collect()
}
