//! Opens the BUILT plugin's editor in an X11 window (via a clack-host instance, as a DAW
//! would), plays a tone through it so the meters move, and writes a PNG of the window.
//!
//! ```text
//! cargo xtask bundle voicecoil-plugin --release
//! xvfb-run -a -s "-screen 0 1024x768x24" \
//!     cargo run -p voicecoil-plugin --example editor_screenshot --release -- /tmp/voicecoil-editor.png
//! ```
//! The PNG goes wherever the argument says (keep it out of the repository).

#[path = "../tests/common/bundle.rs"]
mod bundle;
use bundle::bundle_path;

use clack_extensions::gui::{
    GuiApiType, GuiConfiguration, GuiSize, HostGui, HostGuiImpl, PluginGui, Window,
};
use clack_host::events::event_types::ParamValueEvent;
use clack_host::prelude::*;
use std::ffi::CString;
use std::time::{Duration, Instant};
use x11rb::connection::Connection;
use x11rb::protocol::xproto::{ConnectionExt, CreateWindowAux, ImageFormat, WindowClass};
use x11rb::COPY_DEPTH_FROM_PARENT;

/// A host that offers the CLAP gui extension (nice-plug's editor requires it).
struct GuiHost;
struct GuiShared;

impl SharedHandler<'_> for GuiShared {
    fn request_restart(&self) {}
    fn request_process(&self) {}
    fn request_callback(&self) {}
}

impl HostGuiImpl for GuiShared {
    fn resize_hints_changed(&self) {}
    fn request_resize(&self, _new_size: GuiSize) -> Result<(), HostError> {
        Ok(())
    }
    fn request_show(&self) -> Result<(), HostError> {
        Ok(())
    }
    fn request_hide(&self) -> Result<(), HostError> {
        Ok(())
    }
    fn closed(&self, _was_destroyed: bool) {}
}

impl HostHandlers for GuiHost {
    type Shared<'a> = GuiShared;
    type MainThread<'a> = ();
    type AudioProcessor<'a> = ();

    fn declare_extensions(builder: &mut HostExtensions<Self>, _shared: &GuiShared) {
        builder.register::<HostGui>();
    }
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let out = std::env::args()
        .nth(1)
        .unwrap_or_else(|| "/tmp/voicecoil-editor.png".into());
    let (conn, screen_num) = x11rb::connect(None)?;
    let screen = &conn.setup().roots[screen_num];
    let (w, h) = voicecoil_plugin::editor::EDITOR_SIZE;
    let win = conn.generate_id()?;
    conn.create_window(
        COPY_DEPTH_FROM_PARENT,
        win,
        screen.root,
        0,
        0,
        w as u16,
        h as u16,
        0,
        WindowClass::INPUT_OUTPUT,
        0,
        &CreateWindowAux::new().background_pixel(screen.black_pixel),
    )?;
    conn.map_window(win)?;
    conn.flush()?;

    let path = bundle_path();
    // SAFETY: our own plugin library.
    let entry = unsafe { PluginEntry::load(&path)? };
    let factory = entry.get_plugin_factory().ok_or("no plugin factory")?;
    let id: CString = factory
        .plugin_descriptors()
        .find_map(|d| d.id().map(|c| c.to_owned()))
        .ok_or("no plugin")?;
    let info = HostInfo::new(
        "voicecoil-screenshot",
        "voicecoil",
        "https://example.invalid",
        "0.1",
    )?;
    let mut instance = PluginInstance::<GuiHost>::new(|_| GuiShared, |_| (), &entry, &id, &info)?;

    // Play 1.5 s of a 40 Hz tone at 12 V so the meters show excursion, DC and heating.
    let cfg = PluginAudioConfiguration {
        sample_rate: 48_000.0,
        min_frames_count: 1,
        max_frames_count: 512,
    };
    let mut processor = instance.activate(|_, _| (), cfg)?.start_processing()?;
    let mut in_ports = AudioPorts::with_capacity(2, 1);
    let mut out_ports = AudioPorts::with_capacity(2, 1);
    let drive = ParamValueEvent::new(
        0,
        ClapId::new(voicecoil_plugin::clap_param_id("drive_v")),
        Pckn::match_all(),
        0.59,
    );
    let mut t = 0usize;
    for block in 0..(72_000 / 512) {
        let mut ins: Vec<Vec<f32>> = (0..2)
            .map(|_| {
                (0..512)
                    .map(|k| (2.0 * std::f32::consts::PI * 40.0 * (t + k) as f32 / 48_000.0).sin())
                    .collect()
            })
            .collect();
        let mut outs = vec![vec![0.0f32; 512]; 2];
        let inputs = in_ports.with_input_buffers([AudioPortBuffer {
            latency: 0,
            channels: AudioPortBufferType::f32_input_only(
                ins.iter_mut()
                    .map(|b| InputChannel::variable(b.as_mut_slice())),
            ),
        }]);
        let mut outputs = out_ports.with_output_buffers([AudioPortBuffer {
            latency: 0,
            channels: AudioPortBufferType::f32_output_only(
                outs.iter_mut().map(|b| b.as_mut_slice()),
            ),
        }]);
        let mut ev = EventBuffer::new();
        if block == 0 {
            ev.push(&drive);
        }
        let mut oev = EventBuffer::new();
        processor.process(
            &inputs,
            &mut outputs,
            &InputEvents::from_buffer(&ev),
            &mut OutputEvents::from_buffer(&mut oev),
            None,
            None,
        )?;
        t += 512;
    }

    let handle = instance.plugin_handle();
    let gui: PluginGui = handle.get_extension().ok_or("no gui extension")?;
    gui.create(
        &handle,
        GuiConfiguration {
            api_type: GuiApiType::X11,
            is_floating: false,
        },
    )?;
    let _ = gui.set_scale(&handle, 1.0);
    // SAFETY: `win` lives until the end of main, after `destroy`.
    unsafe { gui.set_parent(&handle, Window::from_x11_handle(u64::from(win) as _))? };
    gui.show(&handle)?;
    let start = Instant::now();
    while start.elapsed() < Duration::from_secs(3) {
        std::thread::sleep(Duration::from_millis(50));
        while let Some(_e) = conn.poll_for_event()? {}
    }
    let img = conn
        .get_image(ImageFormat::Z_PIXMAP, win, 0, 0, w as u16, h as u16, !0)?
        .reply()?;
    // 24/32-bit ZPixmap: B, G, R, X per pixel.
    let rgb: Vec<u8> = img
        .data
        .chunks_exact(4)
        .flat_map(|p| [p[2], p[1], p[0]])
        .collect();
    let file = std::fs::File::create(&out)?;
    let mut enc = png::Encoder::new(std::io::BufWriter::new(file), w, h);
    enc.set_color(png::ColorType::Rgb);
    enc.set_depth(png::BitDepth::Eight);
    enc.write_header()?.write_image_data(&rgb)?;
    gui.destroy(&handle);
    let stopped = processor.stop_processing();
    instance.deactivate(stopped);
    eprintln!("wrote {out}");
    Ok(())
}
