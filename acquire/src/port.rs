//! The serial port shell: opening a port (a real UART or a pty slave) with errors that say
//! what to do, and listing ports. The only place in gyrorig that opens a port.

use std::time::Duration;

use serialport::TTYPort;

use crate::error::{AcquireError, Result};

/// How long a read waits for bytes before the reader looks at its flags again.
pub const READ_TIMEOUT: Duration = Duration::from_millis(50);

/// Opens `path` for exclusive use at `baud`, raw, 8N1.
pub fn open(path: &str, baud: u32) -> Result<TTYPort> {
    let port = path.to_string();
    if !std::path::Path::new(path).exists() {
        return Err(AcquireError::PortMissing { port });
    }
    serialport::new(path, baud)
        .timeout(READ_TIMEOUT)
        .open_native()
        .map_err(|e| {
            let text = e.to_string();
            let busy = [
                "busy",
                "EBUSY",
                "EAGAIN",
                "EWOULDBLOCK",
                "temporarily unavailable",
                "exclusive lock",
            ];
            match e.kind() {
                _ if busy.iter().any(|b| text.contains(b)) => AcquireError::PortBusy { port },
                serialport::ErrorKind::Io(std::io::ErrorKind::NotFound) => AcquireError::PortMissing { port },
                _ => AcquireError::Port { port, source: e },
            }
        })
}

/// A port the system knows.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct PortEntry {
    pub path: String,
    pub kind: String,
}

/// The serial ports of this machine (without libudev: no USB vendor details).
pub fn list() -> Result<Vec<PortEntry>> {
    let ports = serialport::available_ports().map_err(|source| AcquireError::Port {
        port: "(listing)".into(),
        source,
    })?;
    Ok(ports
        .into_iter()
        .map(|p| PortEntry {
            path: p.port_name,
            kind: match p.port_type {
                serialport::SerialPortType::UsbPort(u) => format!("usb {:04x}:{:04x}", u.vid, u.pid),
                serialport::SerialPortType::PciPort => "pci".into(),
                serialport::SerialPortType::BluetoothPort => "bluetooth".into(),
                serialport::SerialPortType::Unknown => "serial".into(),
            },
        })
        .collect())
}
