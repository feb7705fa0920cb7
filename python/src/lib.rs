//! nulltrack's Python module, `nulltrack._native` (the `nulltrack` package re-exports it):
//! scenes from a file or a dictionary with overrides, renders (whole, a farm's passes, a
//! resumed render) with a progress callback, the image, its variance and its layers as numpy
//! arrays, merges of partial renders, the farm's pilot. Errors are `nulltrack.Error` with the
//! command line's messages.
//!
//! A render runs on a thread of its own with the GIL released; the calling thread waits for
//! it, and between waits (every 50 ms) calls the progress callback with the passes done and
//! checks for Ctrl-C. Ctrl-C (or a callback that raises) stops the render after the pass in
//! flight: what it was asked to write holds the finished passes, then the exception is raised.

use nulltrack::files::image::RgbImage;
use nulltrack::job::output::{Output, OutputSpec};
use nulltrack::job::{self, Event, Job, Passes};
use nulltrack::scene::{Edits, Framing, Scene};
use numpy::{PyArray1, PyArrayMethods};
use pyo3::create_exception;
use pyo3::exceptions::{PyException, PyTypeError};
use pyo3::prelude::*;
use pyo3::types::{PyBool, PyDict, PyFloat, PyInt, PyList, PyString, PyTuple};
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::mpsc;
use std::time::Duration;

create_exception!(
    nulltrack,
    Error,
    PyException,
    "A render that cannot run: a bad scene, file, grid or parameter. The message is the one \
     the command line prints: it names the file, the grid or the key."
);

fn error(e: anyhow::Error) -> PyErr {
    Error::new_err(format!("{e:#}"))
}

/// How deep a scene value nests (lists in dicts...): deeper is refused, not recursed into.
const MAX_DEPTH: usize = 32;

/// A Python value as a scene value (`what` names it in an error): bool, int, float, str, a
/// path, a list or tuple, a dict, or a numpy scalar or array.
fn toml_value(what: &str, v: &Bound<PyAny>) -> PyResult<toml::Value> {
    toml_nested(what, v, 0)
}

fn toml_nested(what: &str, v: &Bound<PyAny>, depth: usize) -> PyResult<toml::Value> {
    use toml::Value;
    if depth > MAX_DEPTH {
        return Err(PyTypeError::new_err(format!(
            "{what}: nested more than {MAX_DEPTH} deep (a list or dict that holds itself?)"
        )));
    }
    let deeper = |w: &str, item: &Bound<PyAny>| toml_nested(w, item, depth + 1);
    if v.is_instance_of::<PyBool>() {
        return Ok(Value::Boolean(v.extract()?));
    }
    if v.is_instance_of::<PyInt>() {
        return v
            .extract::<i64>()
            .map(Value::Integer)
            .map_err(|_| PyTypeError::new_err(format!("{what}: {v} does not fit in 64 bits")));
    }
    if v.is_instance_of::<PyFloat>() {
        return Ok(Value::Float(v.extract()?));
    }
    if v.is_instance_of::<PyString>() {
        return Ok(Value::String(v.extract()?));
    }
    if let Ok(d) = v.cast::<PyDict>() {
        return Ok(Value::Table(toml_table(what, d, depth)?));
    }
    if v.is_instance_of::<PyList>() || v.is_instance_of::<PyTuple>() {
        let items = v.try_iter()?;
        return items
            .map(|item| deeper(what, &item?))
            .collect::<PyResult<Vec<_>>>()
            .map(Value::Array);
    }
    if v.hasattr("__fspath__")? {
        let os = v.py().import("os")?;
        return deeper(what, &os.call_method1("fspath", (v,))?);
    }
    // numpy: arrays and scalars know their Python values.
    if v.hasattr("tolist")? {
        return deeper(what, &v.call_method0("tolist")?);
    }
    let kind = v.get_type().name()?;
    Err(PyTypeError::new_err(format!(
        "{what}: a {kind} is not a scene value (expected a bool, a number, a string, a path, \
         a list or a dict)"
    )))
}

fn toml_table(what: &str, d: &Bound<PyDict>, depth: usize) -> PyResult<toml::Table> {
    d.iter()
        .map(|(k, v)| {
            let key: String = k.extract().map_err(|_| {
                PyTypeError::new_err(format!("{what}: the key {k} is not a string"))
            })?;
            let value = toml_nested(&format!("{what}.{key}"), &v, depth + 1)?;
            Ok((key, value))
        })
        .collect()
}

/// `overrides` (`{"camera.resolution": [320, 180]}`) as the command line's `--set` strings,
/// a dict value setting each of its keys.
fn override_strings(overrides: Option<&Bound<PyDict>>) -> PyResult<Vec<String>> {
    fn push(out: &mut Vec<String>, key: &str, value: toml::Value) {
        match value {
            toml::Value::Table(t) if !t.is_empty() => {
                for (k, v) in t {
                    push(out, &format!("{key}.{k}"), v);
                }
            }
            v => out.push(format!("{key}={v}")),
        }
    }
    let mut out = Vec::new();
    for (k, v) in overrides.into_iter().flat_map(|d| d.iter()) {
        let key: String = k
            .extract()
            .map_err(|_| PyTypeError::new_err(format!("overrides: the key {k} is not a string")))?;
        let value = toml_value(&format!("override '{key}'"), &v)?;
        push(&mut out, &key, value);
    }
    Ok(out)
}

/// A scene: read from a scene file (`.toml`) or framed for a bare `.vdb` as `nulltrack render
/// FILE.vdb` frames it, or made from a dictionary; immutable (`with_overrides` makes another).
#[pyclass(module = "nulltrack", name = "Scene", frozen)]
#[derive(Clone)]
struct PyScene {
    scene: Scene,
    /// What was chosen for a bare `.vdb` file (the grids, the up axis, the emission).
    framing: Option<String>,
}

#[pymethods]
impl PyScene {
    #[new]
    #[pyo3(signature = (path, *, overrides=None, grid=None, up=None, motion_blur=false))]
    fn new(
        py: Python<'_>,
        path: PathBuf,
        overrides: Option<&Bound<PyDict>>,
        grid: Option<String>,
        up: Option<&str>,
        motion_blur: bool,
    ) -> PyResult<Self> {
        let up = up
            .map(|u| {
                u.parse()
                    .map_err(|e: String| Error::new_err(format!("up: {e}")))
            })
            .transpose()?;
        let framing = Framing {
            grid,
            up,
            motion_blur,
        };
        let overrides = override_strings(overrides)?;
        // Reading a VDB file or a stage (in a checking child, then here) takes a while.
        let (scene, framing) = py
            .detach(|| Scene::open(&path, &framing, &overrides))
            .map_err(error)?;
        Ok(PyScene { scene, framing })
    }

    /// A scene from a dictionary laid out as a scene file; relative files start from
    /// `path`'s directory and the image is named after it.
    #[staticmethod]
    #[pyo3(signature = (table, *, path=PathBuf::from("scene.toml"), overrides=None))]
    fn from_dict(
        table: &Bound<PyDict>,
        path: PathBuf,
        overrides: Option<&Bound<PyDict>>,
    ) -> PyResult<Self> {
        let table = toml_table("scene", table, 0)?;
        let text = toml::to_string(&table).map_err(|e| error(e.into()))?;
        let path = std::path::absolute(&path).unwrap_or(path);
        let scene = Scene::parse(&text, &path, &override_strings(overrides)?).map_err(error)?;
        Ok(PyScene {
            scene,
            framing: None,
        })
    }

    /// The same scene with `overrides` set, checked again.
    fn with_overrides(&self, overrides: &Bound<PyDict>) -> PyResult<Self> {
        let text = self.scene.to_toml().map_err(error)?;
        let scene = Scene::parse(&text, &self.scene.path, &override_strings(Some(overrides))?)
            .map_err(error)?;
        Ok(PyScene {
            scene,
            framing: self.framing.clone(),
        })
    }

    /// Frame `frame` of a sequence (vdb files named with `####` or `{frame:04}`).
    fn at_frame(&self, frame: u32) -> PyResult<Self> {
        Ok(PyScene {
            scene: self.scene.at_frame(frame).map_err(error)?,
            framing: self.framing.clone(),
        })
    }

    /// The scene as a scene file's text.
    fn to_toml(&self) -> PyResult<String> {
        self.scene.to_toml().map_err(error)
    }

    #[getter]
    fn path(&self) -> PathBuf {
        self.scene.path.clone()
    }

    #[getter]
    fn framing(&self) -> Option<String> {
        self.framing.clone()
    }

    /// (width, height) in pixels.
    #[getter]
    fn resolution(&self) -> (u32, u32) {
        let [w, h] = self.scene.file.camera.resolution;
        (w, h)
    }

    #[getter]
    fn spp(&self) -> u32 {
        self.scene.file.render.spp
    }

    fn __repr__(&self) -> String {
        let (w, h) = self.resolution();
        format!(
            "nulltrack.Scene('{}', {w}x{h}, {} spp)",
            self.scene.path.display(),
            self.spp()
        )
    }
}

/// `scene` (a `Scene`, a path or a dictionary) with `overrides`.
fn scene_of(scene: &Bound<PyAny>, overrides: Option<&Bound<PyDict>>) -> PyResult<PyScene> {
    let scene = if let Ok(s) = scene.cast::<PyScene>() {
        s.get().clone()
    } else if let Ok(d) = scene.cast::<PyDict>() {
        return PyScene::from_dict(d, PathBuf::from("scene.toml"), overrides);
    } else if let Ok(path) = scene.extract::<PathBuf>() {
        return PyScene::new(scene.py(), path, overrides, None, None, false);
    } else {
        let kind = scene.get_type().name()?;
        return Err(PyTypeError::new_err(format!(
            "scene: a {kind}; expected a nulltrack.Scene, a path (.toml, .vdb or a USD stage) or a dict"
        )));
    };
    match overrides {
        Some(o) => scene.with_overrides(o),
        None => Ok(scene),
    }
}

/// A finished render: the image, its variance and layers as numpy arrays, what it holds.
#[pyclass(module = "nulltrack", name = "Render", frozen)]
struct PyRender {
    image: RgbImage,
    /// The passes held, 1-based inclusive ranges.
    passes: Vec<(u32, u32)>,
    seconds: f64,
    interrupted: bool,
    path: Option<PathBuf>,
}

impl PyRender {
    fn of(image: RgbImage, passes: Vec<(u32, u32)>, seconds: f64) -> PyRender {
        PyRender {
            image,
            passes,
            seconds,
            interrupted: false,
            path: None,
        }
    }

    /// Channels by pixel as a (height, width, channels) array.
    fn array<'py>(
        &self,
        py: Python<'py>,
        values: Vec<f32>,
        channels: usize,
    ) -> PyResult<Bound<'py, PyAny>> {
        let shape = [self.image.height, self.image.width, channels];
        Ok(PyArray1::from_vec(py, values).reshape(shape)?.into_any())
    }
}

#[pymethods]
impl PyRender {
    /// The beauty: a (height, width, 3) float32 array of linear Rec.709 radiance.
    #[getter]
    fn image<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        let values = self.image.rgb.iter().flat_map(|v| v.to_array()).collect();
        self.array(py, values, 3)
    }

    /// The variance of each pixel's mean, per channel: (height, width, 3).
    #[getter]
    fn variance<'py>(&self, py: Python<'py>) -> PyResult<Option<Bound<'py, PyAny>>> {
        let Some(var) = &self.image.variance else {
            return Ok(None);
        };
        let values = var.iter().flat_map(|v| v.to_array()).collect();
        self.array(py, values, 3).map(Some)
    }

    /// Every layer beside the beauty, by its EXR name: `A` and `depth` (height, width),
    /// the others (height, width, 3): `sun_direct`, `emission_indirect`, `albedo`, ...
    #[getter]
    fn layers<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        let layers = PyDict::new(py);
        let mut groups: Vec<(&str, Vec<&[f32]>)> = Vec::new();
        for (name, values) in &self.image.extra {
            let layer = name.rsplit_once('.').map_or(name.as_str(), |(l, _)| l);
            match groups.last_mut() {
                Some((l, channels)) if *l == layer => channels.push(values),
                _ => groups.push((layer, vec![values])),
            }
        }
        let n = self.image.width * self.image.height;
        for (layer, channels) in groups {
            let values: Vec<f32> = (0..n)
                .flat_map(|i| channels.iter().map(move |c| c[i]))
                .collect();
            let array = self.array(py, values, channels.len())?;
            let array = match channels.len() {
                1 => array.call_method1("reshape", ((self.image.height, self.image.width),))?,
                _ => array,
            };
            layers.set_item(layer, array)?;
        }
        Ok(layers)
    }

    /// Samples per pixel.
    #[getter]
    fn spp(&self) -> u32 {
        self.image
            .samples
            .as_ref()
            .and_then(|s| s.first())
            .map_or(0, |s| *s as u32)
    }

    /// The passes it holds, as 1-based inclusive (first, last) ranges.
    #[getter]
    fn passes(&self) -> Vec<(u32, u32)> {
        self.passes.clone()
    }

    /// Seconds spent in passes.
    #[getter]
    fn seconds(&self) -> f64 {
        self.seconds
    }

    /// Stopped early (Ctrl-C reaches Python as KeyboardInterrupt; this is for a render
    /// stopped some other way).
    #[getter]
    fn interrupted(&self) -> bool {
        self.interrupted
    }

    /// The EXR the render wrote, if it was asked to write one.
    #[getter]
    fn path(&self) -> Option<PathBuf> {
        self.path.clone()
    }

    /// The EXR header's text attributes (the scene, the majorant, the passes...).
    #[getter]
    fn attributes(&self) -> Vec<(String, String)> {
        self.image.attributes.clone()
    }

    /// Writes the image as `render` does: the EXR, the partial render beside it (its exact
    /// sums, for `merge` and `resume`) unless `partial` is false, a PNG preview if `png`.
    #[pyo3(signature = (path, *, png=false, partial=true, exposure=0.0))]
    fn save(&self, path: PathBuf, png: bool, partial: bool, exposure: f32) -> PyResult<()> {
        let spec = OutputSpec {
            png,
            partial,
            exposure,
            ..OutputSpec::default()
        };
        let out = Output::new(&spec, path).map_err(error)?;
        out.write_images(&self.image).map_err(error)
    }

    fn __repr__(&self) -> String {
        format!(
            "nulltrack.Render({}x{}, {} spp, passes {:?})",
            self.image.width,
            self.image.height,
            self.spp(),
            self.passes
        )
    }
}

/// What the render thread tells the waiting one.
enum Told {
    Pass {
        pass: u32,
        passes: u32,
        spp: u32,
        seconds: f64,
        samples: u64,
    },
    Note(String),
}

/// Waits for `work` on a thread of its own, the GIL released; between waits hands what it
/// tells to `on_told` and checks for Ctrl-C; the first error of either sets `cancel` (the
/// work stops after its pass in flight) and is returned once the work is done.
fn wait_for<T: Send>(
    py: Python<'_>,
    cancel: &AtomicBool,
    work: impl FnOnce(mpsc::Sender<Told>) -> T + Send,
    mut on_told: impl FnMut(Python<'_>, Told) -> PyResult<()> + Send,
) -> PyResult<T> {
    let (tx, rx) = mpsc::channel();
    let (done, raised) = py.detach(move || {
        let mut raised: Option<PyErr> = None;
        let done = std::thread::scope(|s| {
            let worker = s.spawn(move || work(tx));
            loop {
                let told = rx.recv_timeout(Duration::from_millis(50));
                if let Err(mpsc::RecvTimeoutError::Disconnected) = told {
                    break;
                }
                Python::attach(|py| {
                    let r = match told {
                        Ok(t) if raised.is_none() => on_told(py, t),
                        _ => Ok(()),
                    };
                    if let Err(e) = r.and_then(|()| py.check_signals()) {
                        cancel.store(true, Ordering::SeqCst);
                        raised.get_or_insert(e);
                    }
                });
            }
            worker.join()
        });
        (done, raised)
    });
    if let Some(e) = raised {
        return Err(e);
    }
    done.map_err(|_| Error::new_err("the render thread panicked"))
}

/// Renders `scene` and returns the image as arrays; see the package's documentation.
#[pyfunction]
#[pyo3(signature = (
    scene, *, spp=None, pass_spp=None, seed=None, max_depth=None, resolution=None,
    overrides=None, threads=None, passes=None, part=None, resume=None, output=None,
    png=false, partial=true, write_every=None, display_server=None, progress=None
))]
#[allow(clippy::too_many_arguments)]
fn render(
    py: Python<'_>,
    scene: &Bound<PyAny>,
    spp: Option<u32>,
    pass_spp: Option<u32>,
    seed: Option<u64>,
    max_depth: Option<u32>,
    resolution: Option<(u32, u32)>,
    overrides: Option<&Bound<PyDict>>,
    threads: Option<usize>,
    passes: Option<(u32, u32)>,
    part: Option<(u32, u32)>,
    resume: Option<PathBuf>,
    output: Option<PathBuf>,
    png: bool,
    partial: bool,
    write_every: Option<u32>,
    display_server: Option<String>,
    progress: Option<Py<PyAny>>,
) -> PyResult<PyRender> {
    let mut scene = scene_of(scene, overrides)?.scene;
    let edits = Edits {
        spp,
        pass_spp,
        seed,
        max_depth,
        resolution: resolution.map(|(w, h)| [w, h]),
    };
    scene.edit(&edits).map_err(error)?;
    let passes = match (passes, part) {
        (Some(_), Some(_)) => return Err(Error::new_err("passes and part: give one of them")),
        (Some((first, last)), None) => Passes::Range { first, last },
        (None, Some((k, n))) => Passes::Part { k, n },
        (None, None) => Passes::All,
    };
    let display = display_server
        .map(|a| nulltrack::job::display::parse_address(&a))
        .transpose()
        .map_err(|e| Error::new_err(format!("display_server: {e}")))?;
    let job = Job {
        passes,
        resume,
        output: OutputSpec {
            write: output.is_some(),
            exr: output,
            png,
            partial,
            write_every,
            display,
            ..OutputSpec::default()
        },
        threads,
        ..Job::new(scene)
    };
    let cancel = AtomicBool::new(false);
    let logging = py
        .import("logging")?
        .call_method1("getLogger", ("nulltrack",))?;
    let logging = logging.unbind();
    let done = wait_for(
        py,
        &cancel,
        |tx| {
            job.run(&cancel, |event| {
                let told = match event {
                    Event::Pass { report, passes } => Told::Pass {
                        pass: report.pass + 1,
                        passes,
                        spp: report.spp_total,
                        seconds: report.seconds,
                        samples: report.stats.paths,
                    },
                    Event::Note(said) => Told::Note(said.to_string()),
                    _ => return,
                };
                let _ = tx.send(told);
            })
        },
        |py, told| match told {
            Told::Pass {
                pass,
                passes,
                spp,
                seconds,
                samples,
            } => {
                let Some(callback) = &progress else {
                    return Ok(());
                };
                let info = PyDict::new(py);
                info.set_item("pass", pass)?;
                info.set_item("passes", passes)?;
                info.set_item("spp", spp)?;
                info.set_item("seconds", seconds)?;
                info.set_item("samples_per_second", samples as f64 / seconds.max(1e-9))?;
                callback.call1(py, (info,)).map(drop)
            }
            Told::Note(said) => logging.call_method1(py, "warning", (said,)).map(drop),
        },
    )?;
    let rendered = done.map_err(error)?;
    let last = rendered
        .into_iter()
        .last()
        .ok_or_else(|| Error::new_err("the job rendered nothing"))?;
    Ok(PyRender {
        seconds: last.passes.iter().map(|p| p.seconds).sum(),
        interrupted: last.interrupted,
        path: last.output.map(|o| o.exr),
        passes: last.held,
        image: last
            .image
            .ok_or_else(|| Error::new_err("the job kept no image"))?,
    })
}

/// Merges partial renders (files `render` wrote with `passes`/`part`, from any machines) into
/// one render; writes it (with its partial and the merged majorant) where asked.
#[pyfunction]
#[pyo3(signature = (parts, *, output=None, majorant_out=None, png=false, partial=true))]
fn merge(
    py: Python<'_>,
    parts: Vec<PathBuf>,
    output: Option<PathBuf>,
    majorant_out: Option<PathBuf>,
    png: bool,
    partial: bool,
) -> PyResult<PyRender> {
    let merged = py.detach(|| match &output {
        Some(out) => job::merge_files(&parts, out, majorant_out.as_deref(), png, partial),
        None if majorant_out.is_some() => {
            anyhow::bail!("majorant_out: give an output too (the merge writes both)")
        }
        None => job::merge_partials(&parts),
    });
    let merged = merged.map_err(error)?;
    let mut r = PyRender::of(merged.image(&[]), merged.passes.clone(), 0.0);
    r.path = output;
    Ok(r)
}

/// The farm's pilot: learns `scene`'s majorant in `passes` passes of 1 sample per pixel
/// (at `resolution`, default a quarter of the scene's pixels) and writes it to `output`, the
/// grid every worker loads (`overrides={"render.majorant.load": output}`).
#[pyfunction]
#[pyo3(signature = (scene, output, *, passes=8, resolution=None, overrides=None))]
fn learn(
    py: Python<'_>,
    scene: &Bound<PyAny>,
    output: PathBuf,
    passes: u32,
    resolution: Option<(u32, u32)>,
    overrides: Option<&Bound<PyDict>>,
) -> PyResult<()> {
    let scene = scene_of(scene, overrides)?.scene;
    let res = resolution.map(|(w, h)| [w, h]);
    let cancel = AtomicBool::new(false);
    let learned = wait_for(
        py,
        &cancel,
        |_tx| job::learn_into(&scene, passes, res, &output, &cancel),
        |_, _| Ok(()),
    )?;
    learned.map(drop).map_err(error)
}

/// Reads a VDB file (its `grids`, or all) and raises on an error: what `nulltrack._check`
/// runs in a child process before any file is read here.
#[pyfunction]
#[pyo3(signature = (file, grids=Vec::new()))]
fn check_vdb(file: PathBuf, grids: Vec<String>) -> PyResult<()> {
    nulltrack::vdb::VdbFile::check(&file, (!grids.is_empty()).then_some(&grids[..])).map_err(error)
}

/// Reads a USD stage as a render would, without its VDB files, and raises on an error: what
/// `nulltrack._check` runs for a stage.
#[pyfunction]
fn check_usd(file: PathBuf) -> PyResult<()> {
    nulltrack::scene::usd::check(&file).map_err(error)
}

#[pymodule]
fn _native(m: &Bound<'_, PyModule>) -> PyResult<()> {
    let py = m.py();
    // Every file is first read by a child process of this interpreter, so that a file that
    // crashes OpenVDB cannot take the caller down (see nulltrack's `vdb::guard`).
    // The child imports this very package (the directory above it first on its path), not
    // one its working directory might hold.
    let exe: Option<PathBuf> = py.import("sys")?.getattr("executable")?.extract()?;
    let file: PathBuf = m.getattr("__file__")?.extract()?;
    let packages = file.parent().and_then(Path::parent).map(Path::to_path_buf);
    if let (Some(exe), Some(dir)) = (exe.filter(|e| !e.as_os_str().is_empty()), packages) {
        let run = format!(
            "import sys; sys.path.insert(0, {dir:?}); from nulltrack._check import main; \
             sys.exit(main(sys.argv[1:]))",
            dir = dir.to_string_lossy()
        );
        nulltrack::vdb::check_files_with(exe, vec!["-c".into(), run]);
    }
    m.add("Error", py.get_type::<Error>())?;
    m.add("__version__", env!("CARGO_PKG_VERSION"))?;
    m.add_class::<PyScene>()?;
    m.add_class::<PyRender>()?;
    m.add_function(wrap_pyfunction!(render, m)?)?;
    m.add_function(wrap_pyfunction!(merge, m)?)?;
    m.add_function(wrap_pyfunction!(learn, m)?)?;
    m.add_function(wrap_pyfunction!(check_vdb, m)?)?;
    m.add_function(wrap_pyfunction!(check_usd, m)?)?;
    Ok(())
}
