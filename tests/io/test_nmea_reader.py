"""NMEA 0183 reader on small files made here: epochs, heights, velocity, dates, bad input."""
import datetime as dt
import math
from functools import reduce

import numpy as np
import pytest

from insfusion.dataset import Dataset, DatasetError, ImuData
from insfusion.io import load
from insfusion.io.nmea import attach_nmea, read_nmea


def sentence(body: str) -> str:
    cs = reduce(lambda a, c: a ^ ord(c), body, 0)
    return f"${body}*{cs:02X}"


def ddmm(value: float, lat: bool) -> tuple[str, str]:
    hemi = ("N" if value >= 0 else "S") if lat else ("E" if value >= 0 else "W")
    v = abs(value)
    deg = int(v)
    minutes = (v - deg) * 60
    return (f"{deg:02d}{minutes:07.4f}" if lat else f"{deg:03d}{minutes:07.4f}"), hemi


def epoch(hhmmss: str, date: str | None, lat=63.42, lon=10.41, alt=50.0, sep=40.0, qual=1,
          kts=1.0, course=90.0, gst=True, vtg=False):
    la, ns = ddmm(lat, True)
    lo, ew = ddmm(lon, False)
    out = [sentence(f"GPGGA,{hhmmss},{la},{ns},{lo},{ew},{qual},08,0.9,{alt:.1f},M,{sep:.1f},M,,")]
    if date is not None:
        out.append(sentence(f"GPRMC,{hhmmss},{'A' if qual else 'V'},{la},{ns},{lo},{ew},{kts:.1f},{course:.1f},{date},,,A"))
    if vtg:
        out.append(sentence(f"GPVTG,{course:.1f},T,,M,{kts:.1f},N,{kts * 1.852:.3f},K,A"))
    if gst:
        out.append(sentence(f"GPGST,{hhmmss},1.0,1.5,1.0,0.0,1.2,0.8,2.5"))
    out.append(sentence("GPGSA,A,3,04,05,,09,12,,,24,,,,,2.5,1.3,2.1"))
    return out


def write(tmp_path, lines, name="track.nmea"):
    p = tmp_path / name
    p.write_text("\n".join(lines) + "\n")
    return p


def test_epochs_heights_velocity_std(tmp_path):
    lines = epoch("120000.00", "010325") + epoch("120001.00", "010325", alt=51.0) \
        + epoch("120002.00", "010325", qual=0) + epoch("120003.00", "010325", kts=0.0, course=0.0)
    ds = read_nmea(write(tmp_path, lines))
    g = ds.gnss
    assert g.t_s.tolist() == [0.0, 1.0, 3.0]                        # the no-fix epoch dropped
    assert ds.start_time_utc == dt.datetime(2025, 3, 1, 12, 0, 0, tzinfo=dt.timezone.utc)
    np.testing.assert_allclose(g.height_m, [90.0, 91.0, 90.0])      # MSL + geoid separation
    assert abs(math.degrees(g.lat_rad[0]) - 63.42) < 1e-6 and abs(math.degrees(g.lon_rad[0]) - 10.41) < 1e-6
    np.testing.assert_allclose(g.vel_ned_m_s[0, :2], [0.0, 1852 / 3600], atol=1e-12)   # 1 kn due east
    assert np.all(np.isnan(g.vel_ned_m_s[:, 2]))                    # no vertical velocity in NMEA
    np.testing.assert_allclose(g.std_ned_m[0], [1.2, 0.8, 2.5])     # GST lat, lon, alt
    assert ds.imu.t_s.size == 0
    assert any("no fix" in n for n in ds.notes)
    assert any("GSA" in n for n in ds.notes)


def test_vtg_checksum_midnight_and_missing_date(tmp_path):
    lines = epoch("235959.00", None, gst=False, vtg=True) + epoch("000000.00", None, gst=False, vtg=True)
    lines.insert(1, "$GPGGA,235959.50,6325.2000,N,01024.6000,E,1,08,0.9,50.0,M,40.0,M,,*00")  # bad checksum
    lines.append("this line is not NMEA")
    ds = read_nmea(write(tmp_path, lines), date=dt.date(2024, 12, 31))
    assert ds.gnss.t_s.tolist() == [0.0, 1.0]                       # across midnight
    assert ds.start_time_utc.date() == dt.date(2024, 12, 31)
    np.testing.assert_allclose(ds.gnss.vel_ned_m_s[0, 1], 1.852 / 3.6, rtol=1e-6)   # VTG km/h
    assert any("bad checksum" in n for n in ds.notes)
    assert np.all(np.isnan(ds.gnss.std_ned_m))
    assumed = read_nmea(write(tmp_path, lines, "b.nmea"))
    assert assumed.start_time_assumed


def test_msl_only_height_noted(tmp_path):
    la, ns = ddmm(63.42, True)
    lo, ew = ddmm(10.41, False)
    lines = [sentence(f"GPGGA,120000.00,{la},{ns},{lo},{ew},1,08,0.9,50.0,M,,M,,"),
             sentence(f"GPRMC,120000.00,A,{la},{ns},{lo},{ew},0.0,,010325,,,A")]
    ds = read_nmea(write(tmp_path, lines))
    assert ds.gnss.height_m[0] == 50.0
    assert any("MSL altitude" in n for n in ds.notes)
    np.testing.assert_allclose(ds.gnss.vel_ned_m_s[0, :2], [0.0, 0.0])   # stationary, no course


def test_attach_to_an_imu_dataset_by_utc(tmp_path):
    lines = epoch("120010.00", "010325") + epoch("120011.00", "010325")
    p = write(tmp_path, lines)
    start = dt.datetime(2025, 3, 1, 12, 0, 0, tzinfo=dt.timezone.utc)
    t = np.arange(0, 20, 0.01)
    ds = Dataset(imu=ImuData(t_s=t, gyro_rad_s=np.zeros((t.size, 3)), accel_m_s2=np.zeros((t.size, 3))),
                 start_time_utc=start)
    attach_nmea(ds, p)
    assert ds.gnss.t_s.tolist() == [10.0, 11.0]


def test_detect_and_errors(tmp_path):
    p = write(tmp_path, epoch("120000.00", "010325"), name="log.txt")
    assert load(p).notes[0].startswith("format: nmea")
    q = write(tmp_path, [sentence("GPGSV,1,1,00")], name="empty.nmea")
    with pytest.raises(DatasetError, match="empty.nmea: no GGA"):
        read_nmea(q)
    r = write(tmp_path, epoch("120000.00", "010325", qual=0), name="nofix.nmea")
    with pytest.raises(DatasetError, match="nofix.nmea: no usable fix"):
        read_nmea(r)


def test_gga_with_empty_position_fields_is_no_fix_not_0_0(tmp_path):
    """pynmea2 reads empty latitude/longitude fields as 0 deg: such a GGA (some receivers send a
    fix quality with them) must drop its epoch, not put a fix at 0 N 0 E."""
    empty = [sentence("GPGGA,120001.00,,,,,1,08,0.9,50.0,M,40.0,M,,")]
    lines = epoch("120000.00", None) + empty + epoch("120002.00", None)
    ds = read_nmea(write(tmp_path, lines), date=dt.date(2025, 3, 1))
    assert ds.gnss.t_s.tolist() == [0.0, 2.0]
    assert np.all(np.abs(np.degrees(ds.gnss.lat_rad) - 63.42) < 1e-6)
    assert any("1 epoch(s) dropped: GGA with empty latitude or longitude" in n for n in ds.notes)
