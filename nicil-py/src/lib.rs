//! `nicil._native`: the numpy-vectorised core of the `nicil` Python package. The public functions are in
//! `python/nicil/__init__.py`, which broadcasts the inputs and calls these on flat float64 arrays.
use nicil::constants::ion;
use nicil::{Config, Ionisation, Nicil, NicilError as RsNicilError, Output};
use numpy::{IntoPyArray, PyArray1, PyArray2, PyReadonlyArray1, PyReadwriteArray2};
use pyo3::exceptions::{PyTypeError, PyValueError};
use pyo3::prelude::*;
use pyo3::types::{PyBool, PyDict, PyFloat, PyInt, PyList, PyString, PyTuple};

pyo3::create_exception!(
    _native,
    NicilError,
    PyValueError,
    "An input or solve nicil rejected."
);
pyo3::create_exception!(
    _native,
    ConfigError,
    PyValueError,
    "An invalid nicil configuration."
);

fn toml_value(key: &str, v: &Bound<'_, PyAny>) -> PyResult<toml::Value> {
    if v.is_instance_of::<PyBool>() {
        Ok(toml::Value::Boolean(v.extract()?))
    } else if v.is_instance_of::<PyInt>() {
        Ok(toml::Value::Integer(v.extract()?))
    } else if v.is_instance_of::<PyFloat>() {
        Ok(toml::Value::Float(v.extract()?))
    } else if v.is_instance_of::<PyString>() {
        Ok(toml::Value::String(v.extract()?))
    } else if v.is_instance_of::<PyList>() || v.is_instance_of::<PyTuple>() {
        let items: Vec<Bound<'_, PyAny>> = v.try_iter()?.collect::<PyResult<_>>()?;
        Ok(toml::Value::Array(
            items
                .iter()
                .map(|x| toml_value(key, x))
                .collect::<PyResult<_>>()?,
        ))
    } else if let Ok(f) = v.extract::<f64>() {
        Ok(toml::Value::Float(f)) // numpy scalars
    } else {
        Err(PyTypeError::new_err(format!(
            "config `{key}`: unsupported type {}",
            v.get_type().name()?
        )))
    }
}

/// Builds the library from keyword arguments named as NICIL's parameters (the flat TOML keys).
fn library(config: Option<&Bound<'_, PyDict>>) -> PyResult<Nicil> {
    let mut table = toml::Table::new();
    if let Some(d) = config {
        for (k, v) in d.iter() {
            let key: String = k.extract()?;
            let value = toml_value(&key, &v)?;
            table.insert(key, value);
        }
    }
    let cfg: Config =
        toml::Value::Table(table.clone())
            .try_into()
            .map_err(|e: toml::de::Error| {
                // Name the keyword: find the first one that fails on its own.
                let key = table.iter().find_map(|(k, v)| {
                    let one: toml::Table = [(k.clone(), v.clone())].into_iter().collect();
                    toml::Value::Table(one)
                        .try_into::<Config>()
                        .err()
                        .map(|_| k.clone())
                });
                match key {
                    Some(k) => {
                        ConfigError::new_err(format!("configuration `{k}`: {}", e.message()))
                    }
                    None => ConfigError::new_err(format!("configuration: {}", e.message())),
                }
            })?;
    Nicil::new(cfg).map_err(|e| ConfigError::new_err(e.to_string()))
}

fn run(
    py: Python<'_>,
    nicil: &Nicil,
    rho: &[f64],
    t: &[f64],
    b: &[f64],
) -> PyResult<(Vec<Ionisation>, Vec<Output>)> {
    if rho.len() != t.len() || t.len() != b.len() {
        return Err(PyValueError::new_err(
            "rho, T and B must have the same length",
        ));
    }
    let (states, results) = py.allow_threads(|| {
        let mut states = vec![nicil.new_state(); rho.len()];
        let r = nicil.update_batch(rho, t, b, &mut states);
        (states, r)
    });
    let mut out = Vec::with_capacity(results.len());
    for (i, r) in results.into_iter().enumerate() {
        match r {
            Ok(o) => out.push(o),
            Err(e) => return Err(point_error(i, &e)),
        }
    }
    Ok((states, out))
}

fn point_error(i: usize, e: &RsNicilError) -> PyErr {
    NicilError::new_err(format!("point {i}: {e}"))
}

type Arr<'py> = Bound<'py, PyArray1<f64>>;

/// Each point's network unknowns when the call ran cold (None when it ran on a caller's state), and
/// the outputs.
type Solved = (Option<Vec<Vec<f64>>>, Vec<Output>);

/// (eta_ohm, eta_hall, eta_ambi) [cm² s⁻¹] for flat float64 arrays; every point starts cold.
#[pyfunction]
#[pyo3(signature = (rho, temperature, b, config=None))]
fn eta<'py>(
    py: Python<'py>,
    rho: PyReadonlyArray1<'py, f64>,
    temperature: PyReadonlyArray1<'py, f64>,
    b: PyReadonlyArray1<'py, f64>,
    config: Option<&Bound<'py, PyDict>>,
) -> PyResult<(Arr<'py>, Arr<'py>, Arr<'py>)> {
    Library::new(config)?.eta(py, rho, temperature, b, None)
}

/// Everything per point as a dict of flat arrays, with the reference tables' column names.
#[pyfunction]
#[pyo3(signature = (rho, temperature, b, config=None))]
fn ionisation<'py>(
    py: Python<'py>,
    rho: PyReadonlyArray1<'py, f64>,
    temperature: PyReadonlyArray1<'py, f64>,
    b: PyReadonlyArray1<'py, f64>,
    config: Option<&Bound<'py, PyDict>>,
) -> PyResult<Bound<'py, PyDict>> {
    Library::new(config)?.ionisation(py, rho, temperature, b, None)
}

/// The dict of [`ionisation`]: one column per output field, ions and grain charge states per bin
/// (`network` is each point's network unknowns: grain bins (+, −) first, as NICIL's `nden`).
fn breakdown<'py>(
    py: Python<'py>,
    nicil: &Nicil,
    rho: &[f64],
    t: &[f64],
    network: &[&[f64]],
    out: &[Output],
) -> PyResult<Bound<'py, PyDict>> {
    let d = PyDict::new(py);
    let col = |f: &dyn Fn(&Output) -> f64| out.iter().map(f).collect::<Vec<f64>>().into_pyarray(py);
    d.set_item("eta_ohm", col(&|o| o.eta.ohm))?;
    d.set_item("eta_hall", col(&|o| o.eta.hall))?;
    d.set_item("eta_ambi", col(&|o| o.eta.ambi))?;
    d.set_item("sigma_O", col(&|o| o.sigma_o))?;
    d.set_item("sigma_H", col(&|o| o.sigma_h))?;
    d.set_item("sigma_P", col(&|o| o.sigma_p))?;
    d.set_item("rho_n", col(&|o| o.rho_n))?;
    d.set_item("n_gas", col(&|o| o.n_gas))?;
    d.set_item("n_H2", col(&|o| o.n_h2))?;
    d.set_item("n_H", col(&|o| o.n_h))?;
    d.set_item("n_e", col(&|o| o.n_e))?;
    d.set_item("n_e_thermal", col(&|o| o.n_e_thermal))?;
    d.set_item("n_e_CR", col(&|o| o.n_e_cr))?;
    for k in 0..ion::COUNT {
        d.set_item(format!("n_{}", ion::COLUMN[k]), col(&|o| o.ions[k]))?;
    }
    // Grain charge states exist only with the network (none with constant η).
    let na = if network.iter().all(|s| s.len() >= 2 * nicil.bins()) {
        nicil.bins()
    } else {
        0
    };
    for j in 0..na {
        let mut pos = Vec::with_capacity(out.len());
        let mut neu = Vec::with_capacity(out.len());
        let mut neg = Vec::with_capacity(out.len());
        for (i, s) in network.iter().enumerate() {
            let total = nicil
                .grain_number_densities(rho[i], t[i])
                .nth(j)
                .unwrap_or(0.0);
            let (p, m) = (s[2 * j], s[2 * j + 1]);
            pos.push(p);
            neu.push(total - p - m);
            neg.push(m);
        }
        d.set_item(format!("n_gpos_{}", j + 1), pos.into_pyarray(py))?;
        d.set_item(format!("n_gneu_{}", j + 1), neu.into_pyarray(py))?;
        d.set_item(format!("n_gneg_{}", j + 1), neg.into_pyarray(py))?;
    }
    d.set_item("Zbar_grain", col(&|o| o.zbar))?;
    d.set_item("zeta", col(&|o| o.zeta))?;
    d.set_item("mu_n", col(&|o| o.mu_n))?;
    d.set_item(
        "itry",
        out.iter()
            .map(|o| o.itry as i64)
            .collect::<Vec<i64>>()
            .into_pyarray(py),
    )?;
    d.set_item(
        "converged",
        out.iter()
            .map(|o| o.converged)
            .collect::<Vec<bool>>()
            .into_pyarray(py),
    )?;
    Ok(d)
}

/// A configured library kept between calls, with warm per-point states held by the caller as a
/// float64 array of shape (N, nden_len) in NICIL's `nden` layout and updated in place: a particle
/// code calls `eta(rho, T, B, state)` every step and each point starts from its last solution.
#[pyclass(name = "Library", module = "nicil._native", frozen)]
struct Library {
    inner: Nicil,
}

impl Library {
    /// Runs every point on its own row of `state` (in place), or cold without one.
    fn solve(
        &self,
        py: Python<'_>,
        rho: &[f64],
        t: &[f64],
        b: &[f64],
        state: Option<&mut PyReadwriteArray2<'_, f64>>,
    ) -> PyResult<Solved> {
        if rho.len() != t.len() || t.len() != b.len() {
            return Err(PyValueError::new_err(
                "rho, T and B must have the same length",
            ));
        }
        let Some(state) = state else {
            let (states, out) = run(py, &self.inner, rho, t, b)?;
            return Ok((Some(states.into_iter().map(|s| s.network).collect()), out));
        };
        let stride = self.inner.nden_len();
        let shape = state.as_array().shape().to_vec();
        if shape != [rho.len(), stride] {
            return Err(PyValueError::new_err(format!(
                "state has shape {shape:?}; expected ({}, {stride}) = (points, nden_len) from new_state",
                rho.len()
            )));
        }
        // as_slice_mut accepts Fortran order too, whose rows are not a point's state.
        let c_order = state.as_array().is_standard_layout();
        let flat = state
            .as_slice_mut()
            .ok()
            .filter(|_| c_order)
            .ok_or_else(|| {
                PyValueError::new_err("state must be a C-contiguous float64 array (use new_state)")
            })?;
        let inner = &self.inner;
        let results = py.allow_threads(|| inner.update_batch_nden(rho, t, b, flat));
        let mut out = Vec::with_capacity(results.len());
        for (i, r) in results.into_iter().enumerate() {
            out.push(r.map_err(|e| point_error(i, &e))?);
        }
        Ok((None, out))
    }
}

#[pymethods]
impl Library {
    #[new]
    #[pyo3(signature = (config=None))]
    fn new(config: Option<&Bound<'_, PyDict>>) -> PyResult<Self> {
        Ok(Library {
            inner: library(config)?,
        })
    }

    /// Length of one point's state (11 + 2na; 0 with constant η).
    #[getter]
    fn nden_len(&self) -> usize {
        self.inner.nden_len()
    }

    /// Number of grain bins.
    #[getter]
    fn bins(&self) -> usize {
        self.inner.bins()
    }

    /// A cold state for n points: zeros of shape (n, nden_len).
    fn new_state<'py>(&self, py: Python<'py>, n: usize) -> Bound<'py, PyArray2<f64>> {
        PyArray2::zeros(py, [n, self.inner.nden_len()], false)
    }

    /// (eta_ohm, eta_hall, eta_ambi) [cm² s⁻¹] on flat arrays; `state` (from `new_state`) is read as
    /// each point's start and overwritten with its solution.
    #[pyo3(signature = (rho, temperature, b, state=None))]
    fn eta<'py>(
        &self,
        py: Python<'py>,
        rho: PyReadonlyArray1<'py, f64>,
        temperature: PyReadonlyArray1<'py, f64>,
        b: PyReadonlyArray1<'py, f64>,
        mut state: Option<PyReadwriteArray2<'py, f64>>,
    ) -> PyResult<(Arr<'py>, Arr<'py>, Arr<'py>)> {
        let (_, out) = self.solve(
            py,
            rho.as_slice()?,
            temperature.as_slice()?,
            b.as_slice()?,
            state.as_mut(),
        )?;
        let col = |f: fn(&Output) -> f64| out.iter().map(f).collect::<Vec<f64>>().into_pyarray(py);
        Ok((col(|o| o.eta.ohm), col(|o| o.eta.hall), col(|o| o.eta.ambi)))
    }

    /// The dict of the module function `ionisation`, warm from `state` when given.
    #[pyo3(signature = (rho, temperature, b, state=None))]
    fn ionisation<'py>(
        &self,
        py: Python<'py>,
        rho: PyReadonlyArray1<'py, f64>,
        temperature: PyReadonlyArray1<'py, f64>,
        b: PyReadonlyArray1<'py, f64>,
        mut state: Option<PyReadwriteArray2<'py, f64>>,
    ) -> PyResult<Bound<'py, PyDict>> {
        let (rho, t) = (rho.as_slice()?, temperature.as_slice()?);
        let (cold, out) = self.solve(py, rho, t, b.as_slice()?, state.as_mut())?;
        let stride = self.inner.nden_len();
        let flat: &[f64] = match &state {
            Some(s) if cold.is_none() => s.as_slice()?,
            _ => &[],
        };
        let network: Vec<&[f64]> = match &cold {
            Some(states) => states.iter().map(|s| &s[..]).collect(),
            None if stride > 0 => flat.chunks(stride).collect(),
            None => vec![&[][..]; rho.len()],
        };
        breakdown(py, &self.inner, rho, t, &network, &out)
    }
}

/// Validates keyword configuration without computing anything; returns the number of grain bins.
#[pyfunction]
#[pyo3(signature = (config=None))]
fn check_config(config: Option<&Bound<'_, PyDict>>) -> PyResult<usize> {
    Ok(library(config)?.bins())
}

#[pymodule]
fn _native(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_function(wrap_pyfunction!(eta, m)?)?;
    m.add_function(wrap_pyfunction!(ionisation, m)?)?;
    m.add_function(wrap_pyfunction!(check_config, m)?)?;
    m.add_class::<Library>()?;
    m.add("NicilError", m.py().get_type::<NicilError>())?;
    m.add("ConfigError", m.py().get_type::<ConfigError>())?;
    Ok(())
}
