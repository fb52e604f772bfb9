"""`cyclist-state bench` runs the real graph and reports what it promises (small frames here)."""
import json
import subprocess
import sys


def test_bench_reports_latency_stages_and_drops(tmp_path):
    out = tmp_path / 'bench.json'
    res = subprocess.run([sys.executable, '-m', 'cyclist_state_ros.cli', 'bench', '--rate', '5',
                          '--frames', '8', '--width', '512', '--height', '256', '--json',
                          str(out), '--log-dir', str(tmp_path / 'logs')],
                         capture_output=True, text=True, timeout=600)
    assert res.returncode == 0, res.stderr[-3000:]
    result = json.loads(out.read_text())
    for key in ('rate_hz', 'frames', 'latency_median_ms', 'latency_p99_ms', 'dropped_frames',
                'stages'):
        assert key in result
    assert result['rate_hz'] == 5 and result['frames'] == 8
    assert set(result['stages']) == {'detector', 'fitter', 'predictor'}
    assert 0 <= result['dropped_frames'] <= 8 and len(result['per_frame_ms']) == 8
    assert set(result['cpu_percent']) == {'wheel_detector', 'ellipse_fitter',
                                          'collision_predictor'}
    assert 'image stamp -> warning' in res.stdout
    bad = subprocess.run([sys.executable, '-m', 'cyclist_state_ros.cli', 'bench', '--rate', '0'],
                         capture_output=True, text=True, timeout=60)
    assert bad.returncode == 2 and '--rate must be in (0, 100] Hz' in bad.stderr
