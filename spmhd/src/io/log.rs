//! The per-step log, `log.csv`: one row per logged step ([`LogRow`], columns from its serde field
//! names), `# ...` comment rows for restarts and the closing summary. Written and read with `csv`.
use crate::error::{Result, SpmhdError};
use serde::{Deserialize, Serialize};
use std::fs::File;
use std::path::{Path, PathBuf};

/// One logged step. Floats are written in the shortest form that reads back exactly.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct LogRow {
    pub step: u64,
    pub t: f64,
    pub dt: f64,
    /// The limit that set dt (`timestep::Limit::name`).
    pub dt_limit: String,
    pub ekin: f64,
    pub etherm: f64,
    pub emag: f64,
    /// E_pot (self-gravity; 0 without). Absent in logs written before it: read as 0.
    #[serde(default)]
    pub epot: f64,
    pub etot: f64,
    pub divb_mean: f64,
    pub divb_max: f64,
    /// Largest density (code units) and, at that particle, |B| and η_O, η_H, η_A (code units;
    /// `diagnostics::collapse::Monitors`). Absent in older logs: read as 0.
    #[serde(default)]
    pub rho_max: f64,
    #[serde(default)]
    pub b_at_rho_max: f64,
    #[serde(default)]
    pub eta_o_at_rho_max: f64,
    #[serde(default)]
    pub eta_h_at_rho_max: f64,
    #[serde(default)]
    pub eta_a_at_rho_max: f64,
    /// E_cons = E_kin + E_mag + E_pot + Σ m u + Σ m u_b(ρ) (code units).
    #[serde(default)]
    pub econs: f64,
    /// Σ m r × v about the origin and |Σ m v|.
    #[serde(default)]
    pub lx: f64,
    #[serde(default)]
    pub ly: f64,
    #[serde(default)]
    pub lz: f64,
    #[serde(default)]
    pub momentum: f64,
    /// CPU time of the process when the step ended \[s\] (user + system, all threads; 0 where the
    /// platform does not give it, and in older logs).
    #[serde(default)]
    pub cpu_s: f64,
    pub velocity_iterations: usize,
    pub diffusion_evaluations: usize,
    /// Particles evaluated in the step (all with global steps).
    #[serde(default)]
    pub active: usize,
    /// Shallowest and deepest occupied timestep bin after the step (0, 0 with global steps).
    #[serde(default)]
    pub bin_min: u8,
    #[serde(default)]
    pub bin_max: u8,
}

/// An open log.
pub struct StepLog {
    path: PathBuf,
    w: csv::Writer<File>,
}

fn io(path: &Path, e: impl Into<std::io::Error>) -> SpmhdError {
    SpmhdError::Io {
        path: path.display().to_string(),
        source: e.into(),
    }
}

fn csv_err(path: &Path, e: csv::Error) -> SpmhdError {
    SpmhdError::Io {
        path: path.display().to_string(),
        source: std::io::Error::other(e.to_string()),
    }
}

impl StepLog {
    /// A new log (the header is written with the first row).
    pub fn create(path: &Path) -> Result<Self> {
        let f = File::create(path).map_err(|e| io(path, e))?;
        Ok(StepLog {
            path: path.to_path_buf(),
            w: csv::WriterBuilder::new().flexible(true).from_writer(f),
        })
    }

    /// Continue the log of a run restarted at step `keep`: rows written after that step by the
    /// interrupted run (and its closing summary) are dropped, so each step appears once, and a
    /// `# restart` comment is added. Without a log, a new one is started.
    pub fn resume(path: &Path, keep: u64, time: f64) -> Result<Self> {
        if !path.exists() {
            return StepLog::create(path);
        }
        let mut r = csv::ReaderBuilder::new()
            .flexible(true)
            .from_path(path)
            .map_err(|e| csv_err(path, e))?;
        let header = r.headers().map_err(|e| csv_err(path, e))?.clone();
        if header.is_empty() {
            return StepLog::create(path);
        }
        let mut kept: Vec<csv::StringRecord> = Vec::new();
        for rec in r.records() {
            let rec = rec.map_err(|e| csv_err(path, e))?;
            let first = rec.get(0).unwrap_or("");
            let keep_it = if first.starts_with('#') {
                first.starts_with("# restart")
            } else {
                let row: LogRow = rec
                    .deserialize(Some(&header))
                    .map_err(|e| csv_err(path, e))?;
                row.step <= keep
            };
            if keep_it {
                kept.push(rec);
            }
        }
        let tmp = path.with_extension("csv.tmp");
        {
            let mut w = csv::WriterBuilder::new()
                .flexible(true)
                .from_path(&tmp)
                .map_err(|e| csv_err(&tmp, e))?;
            w.write_record(&header).map_err(|e| csv_err(&tmp, e))?;
            for rec in &kept {
                w.write_record(rec).map_err(|e| csv_err(&tmp, e))?;
            }
            w.flush().map_err(|e| io(&tmp, e))?;
        }
        std::fs::rename(&tmp, path).map_err(|e| io(path, e))?;
        let f = std::fs::OpenOptions::new()
            .append(true)
            .open(path)
            .map_err(|e| io(path, e))?;
        let mut log = StepLog {
            path: path.to_path_buf(),
            // The header is there already.
            w: csv::WriterBuilder::new()
                .flexible(true)
                .has_headers(false)
                .from_writer(f),
        };
        log.comment(&format!("restart from step {keep} at t = {time:e}"))?;
        Ok(log)
    }

    pub fn row(&mut self, r: &LogRow) -> Result<()> {
        self.w.serialize(r).map_err(|e| csv_err(&self.path, e))
    }

    /// A `# text` row (`text` must not hold a comma or newline, which would split the row).
    pub fn comment(&mut self, text: &str) -> Result<()> {
        self.w
            .write_record([format!("# {text}")])
            .map_err(|e| csv_err(&self.path, e))?;
        self.flush()
    }

    pub fn flush(&mut self) -> Result<()> {
        self.w.flush().map_err(|e| io(&self.path, e))
    }

    /// Read back the step rows of a log (comment rows skipped).
    pub fn read(path: &Path) -> Result<Vec<LogRow>> {
        let mut r = csv::ReaderBuilder::new()
            .flexible(true)
            .comment(Some(b'#'))
            .from_path(path)
            .map_err(|e| csv_err(path, e))?;
        r.deserialize()
            .collect::<std::result::Result<Vec<LogRow>, _>>()
            .map_err(|e| csv_err(path, e))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn row(step: u64) -> LogRow {
        LogRow {
            step,
            t: 0.1 * step as f64,
            dt: 0.1,
            dt_limit: "courant".into(),
            ekin: 1.0 / 3.0,
            etherm: 0.0,
            emag: 1e-300,
            epot: 0.0,
            etot: 1.0 / 3.0,
            divb_mean: 1e-3,
            divb_max: 2e-3,
            velocity_iterations: 0,
            diffusion_evaluations: 4,
            active: 0,
            bin_min: 0,
            bin_max: 0,
            rho_max: 2.5,
            econs: -1.0 / 7.0,
            ..LogRow::default()
        }
    }

    #[test]
    fn resume_keeps_rows_up_to_the_restart_step_exactly() {
        let dir = std::env::temp_dir().join(format!("spmhd-log-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("log.csv");
        let mut log = StepLog::create(&path).unwrap();
        for s in 1..=5 {
            log.row(&row(s)).unwrap();
        }
        log.comment("error x = 1").unwrap();
        drop(log);
        let text = std::fs::read_to_string(&path).unwrap();
        assert!(text.starts_with("step,t,dt,dt_limit,"), "{text}");
        let mut log = StepLog::resume(&path, 3, 0.3).unwrap();
        log.row(&row(4)).unwrap();
        log.flush().unwrap();
        let rows = StepLog::read(&path).unwrap();
        std::fs::remove_dir_all(&dir).ok();
        // Floats read back bitwise; steps 4, 5 of the first run and its summary are gone.
        assert_eq!(rows, vec![row(1), row(2), row(3), row(4)]);
    }
}
